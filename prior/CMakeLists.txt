# The tiny prior's own room: its training data and benchmark ground truth, its trainer and
# sampler, and `bench-edits`. Nothing here is linked into a scorer, renderer or coordinator.

# Captioned renders of builtin:creature and the ground truth they were painted from (no torch).
add_library(pb_prior_dataset STATIC prior_dataset.cc)
target_link_libraries(pb_prior_dataset PUBLIC pb_geometry PRIVATE Threads::Threads)

# `train-prior` and `sample-prior` (LibTorch; torch stays out of the headers).
add_library(pb_prior_training STATIC prior_training.cc prior_sampler.cc)
target_link_libraries(pb_prior_training PUBLIC pb_common PRIVATE pb_scorer_tiny pb_scorer torch)

# `bench-edits` and `eval-prior`: held-out edit tasks, methods, their scores, the oracle prior and
# whether the prior draws the patterns it names.
add_library(pb_edit_benchmark STATIC edit_benchmark.cc bench_tasks.cc oracle_stage.cc pattern_match.cc prior_evaluation.cc
  pattern_drawing.cc)
target_link_libraries(pb_edit_benchmark PUBLIC pb_coordinator pb_prior_dataset PRIVATE pb_prior_training pb_scorer_tiny pb_structured_text
  nlohmann_json::nlohmann_json)
