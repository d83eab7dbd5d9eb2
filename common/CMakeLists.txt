# Torch-free helpers shared by every process: status, images and their files, progress, RNG.
add_library(pb_common STATIC
  image_io.cc
  atomic_file.cc
  progress.cc
)
target_include_directories(pb_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pb_common PUBLIC absl::status absl::statusor absl::strings absl::str_format
  PRIVATE OpenEXR::OpenEXR PkgConfig::STB Threads::Threads)
