# Cascade stages (no torch for the mocks): schedules, request validation, mock backends.
add_library(pb_scorer STATIC
  noise_schedule.cc
  cascade_stage.cc
  mock_stages.cc
  colour_words.cc
)
target_link_libraries(pb_scorer PUBLIC pb_common)
