# The wire contract, compiled for C++ messages and gRPC stubs. Protos import each other relative
# to this folder, so the generated headers keep the package path:
# #include "paintbrush/v1/scorer.grpc.pb.h". (APPEND_PATH would flatten them to "scorer.pb.h";
# protoc's include root is this folder instead, build-stack.md pitfall 3.)
add_library(pb_proto STATIC
  paintbrush/v1/tensor.proto
  paintbrush/v1/scorer.proto
  paintbrush/v1/renderer.proto
  paintbrush/v1/coordinator.proto
  grpc/health/v1/health.proto
)
target_link_libraries(pb_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(pb_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET pb_proto LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET pb_proto LANGUAGE grpc
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
# Generated code is not ours to keep warning-clean.
target_compile_options(pb_proto PRIVATE -w)
