cmake_minimum_required(VERSION 3.25)
project(paintbrush VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(PB_BUILD_TESTS "Build the test suites" ON)
option(PB_BUILD_BENCH "Build the benchmarks" ON)
# A build folder of its own with clang (tools/fuzz): ASan+UBSan libFuzzer harnesses of the
# decoders, and only the torch-free libraries they link.
option(PB_FUZZ "Build only the fuzz harnesses of tests/fuzz (clang)" OFF)

set(THREADS_PREFER_PTHREAD_FLAG ON)
find_package(Threads REQUIRED)
find_package(absl CONFIG REQUIRED)
# Another LibTorch than Debian's (e.g. PyTorch's CUDA build, Dockerfile target runtime-cuda);
# PB_REQUIRE_CUDA refuses one without CUDA at configure time.
set(PB_LIBTORCH_DIR "" CACHE PATH "unpacked LibTorch to link instead of Debian's (cmake/libtorch_dir.cmake)")
option(PB_REQUIRE_CUDA "fail unless the LibTorch has CUDA (with PB_LIBTORCH_DIR)" OFF)
if(NOT PB_FUZZ)
  if(PB_LIBTORCH_DIR)
    include(cmake/libtorch_dir.cmake)
  else()
    if(PB_REQUIRE_CUDA)
      message(FATAL_ERROR "PB_REQUIRE_CUDA needs PB_LIBTORCH_DIR: Debian's libtorch is CPU-only")
    endif()
    find_package(Torch 1.13 REQUIRED)
  endif()
endif()
find_package(OpenEXR 3.1 CONFIG REQUIRED)
find_package(TinyGLTF CONFIG REQUIRED)
# Compressed glTF geometry (KHR_draco_mesh_compression, EXT_meshopt_compression).
find_package(draco CONFIG REQUIRED)
find_package(meshoptimizer CONFIG REQUIRED)
find_package(nlohmann_json 3 CONFIG REQUIRED)
find_package(yaml-cpp CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
# The scorer service: FindProtobuf module (Debian ships no protobuf config), gRPC's config,
# prometheus-cpp's config (it has no version file, so no version here).
find_package(Protobuf 3.21 REQUIRED)
find_package(gRPC 1.51 CONFIG REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)

# Torch adds its own flags to CMAKE_CXX_FLAGS; keep only ours warning-clean.
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

if(PB_FUZZ)
  include(tests/fuzz/sanitizers.cmake)
  # The libraries are defined as usual; only those a harness links get built.
  foreach(dir common renderer proto scorer coordinator prior)
    add_subdirectory(${dir} EXCLUDE_FROM_ALL)
  endforeach()
  add_subdirectory(tests/fuzz)
  return()
endif()

# The folders are the processes; each builds a library, the CLI links them.
add_subdirectory(common)
add_subdirectory(renderer)
add_subdirectory(proto)
add_subdirectory(scorer)
add_subdirectory(coordinator)
add_subdirectory(prior)
add_subdirectory(tools)

if(PB_BUILD_TESTS)
  enable_testing()
  find_package(GTest CONFIG REQUIRED)
  add_subdirectory(tests)
endif()
if(PB_BUILD_BENCH)
  find_package(benchmark CONFIG REQUIRED)
  add_subdirectory(bench)
endif()
