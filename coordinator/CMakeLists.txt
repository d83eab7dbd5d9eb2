# The edit loop and its control plane: config, prompts, timestep schedule, CSD weighting.
file(GLOB pb_coordinator_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(pb_coordinator STATIC ${pb_coordinator_sources})
target_link_libraries(pb_coordinator PUBLIC pb_model pb_scorer pb_scorer_service PRIVATE nlohmann_json::nlohmann_json yaml-cpp)
