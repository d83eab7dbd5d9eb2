# One libFuzzer executable per decoder, <name>_fuzzer from <name>_fuzzer.cc; tools/fuzz runs
# them on corpus/<name> (seeds) and regressions/<name> (inputs that once crashed).
# Decoder sources whose libraries would bring torch or gRPC along are compiled in directly.
function(pb_fuzzer name)
  add_executable(${name}_fuzzer ${name}_fuzzer.cc)
  target_include_directories(${name}_fuzzer PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name}_fuzzer PRIVATE ${ARGN})
  target_link_options(${name}_fuzzer PRIVATE -fsanitize=fuzzer)
endfunction()

# Harness helpers: the fuzz input as a scratch file, invariant checks.
add_library(pb_fuzz_support STATIC fuzz_support.cc)
target_include_directories(pb_fuzz_support PUBLIC ${PROJECT_SOURCE_DIR})

# The messages alone (pb_proto also compiles the gRPC stubs). protobuf_generate would place
# the outputs of protos outside this folder wrongly, hence protoc by hand.
set(pb_fuzz_protos paintbrush/v1/tensor.proto paintbrush/v1/scorer.proto paintbrush/v1/renderer.proto)
set(pb_fuzz_proto_sources)
set(pb_fuzz_proto_files)
foreach(proto ${pb_fuzz_protos})
  string(REPLACE ".proto" "" stem ${proto})
  list(APPEND pb_fuzz_proto_sources ${CMAKE_CURRENT_BINARY_DIR}/${stem}.pb.cc ${CMAKE_CURRENT_BINARY_DIR}/${stem}.pb.h)
  list(APPEND pb_fuzz_proto_files ${PROJECT_SOURCE_DIR}/proto/${proto})
endforeach()
add_custom_command(OUTPUT ${pb_fuzz_proto_sources}
  COMMAND protobuf::protoc -I${PROJECT_SOURCE_DIR}/proto --cpp_out=${CMAKE_CURRENT_BINARY_DIR} ${pb_fuzz_protos}
  DEPENDS ${pb_fuzz_proto_files})
add_library(pb_fuzz_proto STATIC ${pb_fuzz_proto_sources})
target_link_libraries(pb_fuzz_proto PUBLIC protobuf::libprotobuf)
target_include_directories(pb_fuzz_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_compile_options(pb_fuzz_proto PRIVATE -w)

add_library(pb_fuzz_codec STATIC ${PROJECT_SOURCE_DIR}/common/tensor_codec.cc
  ${PROJECT_SOURCE_DIR}/scorer/score_request_codec.cc)
target_link_libraries(pb_fuzz_codec PUBLIC pb_scorer pb_fuzz_proto)

add_library(pb_fuzz_config STATIC
  ${PROJECT_SOURCE_DIR}/coordinator/edit_config.cc
  ${PROJECT_SOURCE_DIR}/coordinator/prompts.cc
  ${PROJECT_SOURCE_DIR}/renderer/edit_memory.cc
  ${PROJECT_SOURCE_DIR}/renderer/hash_grid_layout.cc)
target_link_libraries(pb_fuzz_config PUBLIC pb_common PRIVATE pb_structured_text)

pb_fuzzer(obj pb_fuzz_support pb_geometry)
pb_fuzzer(gltf pb_fuzz_support pb_geometry)
pb_fuzzer(score_request pb_fuzz_support pb_fuzz_codec)
add_library(pb_fuzz_renderer_requests STATIC ${PROJECT_SOURCE_DIR}/renderer/renderer_requests.cc)
target_link_libraries(pb_fuzz_renderer_requests PUBLIC pb_fuzz_codec)
pb_fuzzer(renderer_request pb_fuzz_support pb_fuzz_renderer_requests)
pb_fuzzer(edit_config pb_fuzz_support pb_fuzz_config)
add_library(pb_fuzz_bench_tasks STATIC ${PROJECT_SOURCE_DIR}/prior/bench_tasks.cc
  ${PROJECT_SOURCE_DIR}/prior/prior_dataset.cc)
target_link_libraries(pb_fuzz_bench_tasks PUBLIC pb_geometry PRIVATE pb_structured_text)
pb_fuzzer(bench_tasks pb_fuzz_support pb_fuzz_bench_tasks)

add_library(pb_fuzz_checkpoint_state STATIC ${PROJECT_SOURCE_DIR}/coordinator/checkpoint_state.cc)
target_link_libraries(pb_fuzz_checkpoint_state PUBLIC pb_common PRIVATE pb_structured_text)
pb_fuzzer(checkpoint_state pb_fuzz_support pb_fuzz_checkpoint_state)
