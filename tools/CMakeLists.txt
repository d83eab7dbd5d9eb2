# The single user binary: `paintbrush <subcommand>`.
file(GLOB pb_cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cc)
add_executable(paintbrush ${pb_cli_sources})
target_link_libraries(paintbrush PRIVATE pb_coordinator pb_model pb_geometry pb_scorer pb_common
  nlohmann_json::nlohmann_json
  # `paintbrush scorer`: the gRPC service, its torchscript backend, reflection, and the
  # Exposer's thread-stack fix.
  pb_scorer_main pb_scorer_service pb_scorer_torch pb_scorer_tiny pb_edit_benchmark pb_prior_training pb_prior_dataset gRPC::grpc++_reflection pb_thread_stack_fix
  # `paintbrush renderer`: the renderer service; `coordinator` and its clients.
  pb_renderer_service pb_coordinator_service)
set_target_properties(paintbrush PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
