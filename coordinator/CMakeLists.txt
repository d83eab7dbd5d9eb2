# The edit loop and its control plane: config, prompts, timestep schedule, CSD weighting.
add_library(pb_coordinator STATIC
  checkpoint_state.cc
  edit_config.cc
  edit_loop.cc
  prompts.cc
  score_distillation.cc
)
target_link_libraries(pb_coordinator PUBLIC pb_model pb_scorer pb_scorer_service pb_structured_text PRIVATE nlohmann_json::nlohmann_json)

# The durable job records, apart so that their tests and tools need neither torch nor gRPC.
find_package(SQLite3 REQUIRED)
add_library(pb_job_store STATIC job_store.cc)
target_link_libraries(pb_job_store PUBLIC pb_common absl::status absl::statusor
  PRIVATE SQLite::SQLite3 absl::strings)

# The coordinator process: job engine over renderer and scorer pools, EditService, metrics.
add_library(pb_coordinator_service STATIC
  renderer_pool.cc
  pooled_renderer.cc
  edit_scheduler.cc
  coordinator_server.cc
  coordinator_metrics.cc
  coordinator_main.cc
)
target_link_libraries(pb_coordinator_service PUBLIC pb_coordinator pb_renderer_service pb_job_store pb_proto
  pb_grpc_server gRPC::grpc++ pb_metrics prometheus-cpp::core)
