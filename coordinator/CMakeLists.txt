# The edit loop and its control plane: config, prompts, timestep schedule, CSD weighting.
add_library(pb_coordinator STATIC
  checkpoint_state.cc
  edit_config.cc
  edit_loop.cc
  edit_renderer.cc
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
  edit_scheduler.cc
  edit_service.cc
  coordinator_metrics.cc
)
target_link_libraries(pb_coordinator_service PUBLIC pb_coordinator pb_renderer_service pb_job_store pb_proto
  gRPC::grpc++ gRPC::grpc++_reflection pb_metrics prometheus-cpp::core)

# `paintbrush bench-edits`: held-out edit tasks, methods and their scores.
add_library(pb_edit_benchmark STATIC edit_benchmark.cc bench_tasks.cc oracle_stage.cc prior_evaluation.cc)
target_link_libraries(pb_edit_benchmark PUBLIC pb_coordinator PRIVATE nlohmann_json::nlohmann_json)
