include(GoogleTest)

# Helpers shared by several suites (running real peer tools).
add_library(pb_test_support STATIC support/run_command.cc support/scratch_dir.cc)
target_include_directories(pb_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pb_test_support PUBLIC GTest::gtest)

# One test executable per folder; each folder links the library it tests.
function(pb_test_suite name folder)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cc)
  if(NOT sources)
    return()
  endif()
  file(GLOB helpers CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_util.cc)
  add_executable(${name} ${sources} ${helpers})
  target_link_libraries(${name} PRIVATE ${ARGN} pb_test_support GTest::gtest GTest::gmock GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    PB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    PB_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared"
    PB_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES LABELS ${folder})
endfunction()

pb_test_suite(common_tests common pb_common)
pb_test_suite(geometry_tests geometry pb_geometry)
pb_test_suite(scorer_tests scorer pb_scorer)
pb_test_suite(torchscript_tests torchscript pb_scorer_torch torch)
pb_test_suite(model_tests model pb_model torch)
pb_test_suite(coordinator_tests coordinator pb_coordinator torch nlohmann_json::nlohmann_json)
# The renderer service over loopback, against an in-process EditModel.
pb_test_suite(renderer_service_tests renderer_service pb_renderer_service)
# Scorer service over loopback sockets; some tests run the real `paintbrush scorer`,
# a Python client and promtool against it.
pb_test_suite(service_tests service pb_scorer_service pb_thread_stack_fix nlohmann_json::nlohmann_json)
if(TARGET service_tests)
  add_dependencies(service_tests paintbrush)
endif()
# End-to-end tests run the real `paintbrush` binary and peers (gltf-validator, exrheader).
pb_test_suite(cli_tests cli pb_common pb_geometry nlohmann_json::nlohmann_json)
if(TARGET cli_tests)
  add_dependencies(cli_tests paintbrush)
endif()
