# Torch-free helpers shared by every process: status, images and their files, progress, RNG.
add_library(pb_common STATIC
  image_io.cc
  atomic_file.cc
  progress.cc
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
