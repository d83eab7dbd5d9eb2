# Torch-free helpers shared by every process: status, images and their files, progress, RNG.
add_library(pb_common STATIC
  image_io.cc
  machine_memory.cc
  atomic_file.cc
  progress.cc
  process_signals.cc
)
target_include_directories(pb_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pb_common PUBLIC absl::status absl::statusor absl::strings absl::str_format
  PRIVATE OpenEXR::OpenEXR PkgConfig::STB Threads::Threads)

# Link into every executable that starts a prometheus Exposer (civetweb threads with OpenBLAS
# loaded; see thread_stack_fix.cc). An OBJECT library, so the wrapper lands in the executable
# itself, which must export it for shared libraries to bind to it.
add_library(pb_thread_stack_fix OBJECT thread_stack_fix.cc)
target_link_libraries(pb_thread_stack_fix PUBLIC ${CMAKE_DL_LIBS})
target_link_options(pb_thread_stack_fix INTERFACE
  "LINKER:--export-dynamic-symbol=pthread_attr_setstacksize")

# TLS / mutual-TLS credentials and bearer tokens for every gRPC server and client.
add_library(pb_grpc_security STATIC grpc_security.cc)
target_link_libraries(pb_grpc_security PUBLIC pb_common gRPC::grpc++ PRIVATE absl::strings)

# The /metrics endpoint of every process (scorer, renderer, coordinator): Exposer, process_*
# metrics and paintbrush_build_info{version,git_sha}, the sha being the one at configure time.
# CodeCounters: a counter per gRPC status code, the shape every server's request metrics share.
add_library(pb_metrics STATIC metrics_endpoint.cc code_counters.cc)
target_link_libraries(pb_metrics PUBLIC pb_common prometheus-cpp::core PRIVATE prometheus-cpp::pull
  absl::strings)
execute_process(COMMAND git rev-parse --short=12 HEAD
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
  OUTPUT_VARIABLE pb_git_sha OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT pb_git_sha)
  set(pb_git_sha unknown)
endif()
set_source_files_properties(metrics_endpoint.cc PROPERTIES COMPILE_DEFINITIONS
  "PB_VERSION=\"${PROJECT_VERSION}\";PB_GIT_SHA=\"${pb_git_sha}\"")

# The skeleton of every gRPC server: builder, health, reflection, /metrics, drain's end, status
# mapping.
add_library(pb_grpc_server STATIC grpc_server.cc)
target_link_libraries(pb_grpc_server PUBLIC pb_common pb_grpc_security pb_metrics gRPC::grpc++
  PRIVATE gRPC::grpc++_reflection absl::strings absl::time)

# ImageBatch <-> the wire Tensor, for every service and client that sends images.
add_library(pb_tensor_codec STATIC tensor_codec.cc)
target_link_libraries(pb_tensor_codec PUBLIC pb_common pb_proto PRIVATE absl::strings)

# The bounded JSON/YAML parsers every outside document goes through (configs, state files,
# task lists).
add_library(pb_structured_text STATIC structured_text.cc)
target_link_libraries(pb_structured_text PUBLIC pb_common nlohmann_json::nlohmann_json PRIVATE yaml-cpp absl::strings)
