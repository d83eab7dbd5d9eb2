# Cascade stages (no torch for the mocks): schedules, request validation, mock backends.
add_library(pb_scorer STATIC
  noise_schedule.cc
  cascade_stage.cc
  mock_stages.cc
  colour_words.cc
)
target_link_libraries(pb_scorer PUBLIC pb_common)

# DeepFloyd IF stages as TorchScript modules (type "torchscript"); torch stays out of its header.
# libsentencepiece bundles and exports its own protobuf-lite, which clashes with the libprotobuf
# that LibTorch loads; the shim module is dlopen'ed with a symbol scope of its own.
pkg_check_modules(SPM REQUIRED IMPORTED_TARGET sentencepiece)
add_library(pb_sentencepiece_shim MODULE sentencepiece_shim.cc)
target_include_directories(pb_sentencepiece_shim PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(pb_sentencepiece_shim PRIVATE PkgConfig::SPM)
set_target_properties(pb_sentencepiece_shim PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

# Device/dtype params and the z_s order, shared by the learned backends.
add_library(pb_torch_placement STATIC torch_placement.cc)
target_include_directories(pb_torch_placement PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pb_torch_placement PUBLIC pb_scorer torch)

add_library(pb_scorer_torch STATIC torchscript_stage.cc text_encoder.cc)
target_link_libraries(pb_scorer_torch PUBLIC pb_scorer
  PRIVATE pb_torch_placement torch nlohmann_json::nlohmann_json pb_structured_text ${CMAKE_DL_LIBS})
target_compile_definitions(pb_scorer_torch PRIVATE
  PB_SENTENCEPIECE_SHIM="$<TARGET_FILE:pb_sentencepiece_shim>")
add_dependencies(pb_scorer_torch pb_sentencepiece_shim)

# The scorer as a gRPC service and its client (no torch: backends come in through CreateStage).
add_library(pb_scorer_service STATIC
  score_request_codec.cc
  dynamic_batcher.cc
  scorer_server.cc
  scorer_metrics.cc
  scorer_client.cc
)
target_link_libraries(pb_scorer_service PUBLIC pb_scorer pb_proto pb_tensor_codec pb_grpc_server gRPC::grpc++
  pb_metrics prometheus-cpp::core absl::synchronization absl::time)

# The project's own cascaded prior (type "tiny"): networks and backend (its trainer and sampler
# are in prior/). Its committed weights are the default folder.
add_library(pb_scorer_tiny STATIC tiny_unet.cc tiny_prior.cc tiny_stage.cc)
target_link_libraries(pb_scorer_tiny PUBLIC pb_scorer PRIVATE pb_torch_placement torch nlohmann_json::nlohmann_json pb_structured_text)
target_compile_definitions(pb_scorer_tiny PRIVATE PB_TINY_PRIOR_DIR="${PROJECT_SOURCE_DIR}/scorer/models/tiny")

# The scorer process put together (scorer_main.h): the service and every backend it can serve.
add_library(pb_scorer_main STATIC scorer_main.cc)
target_link_libraries(pb_scorer_main PUBLIC pb_scorer_service PRIVATE pb_scorer_torch pb_scorer_tiny absl::strings)
