# The target `torch` from an unpacked LibTorch distribution (PB_LIBTORCH_DIR), instead of
# Debian's CPU-only libtorch-dev. Used by the Dockerfile's CUDA scorer image (target
# runtime-cuda) with PyTorch's own cxx11-ABI CUDA build. TorchConfig.cmake is not used: in a
# CUDA build it calls find_package(CUDA), which needs the whole CUDA toolkit (nvcc) at configure
# time, and this project compiles no CUDA code; the shared libraries are all it needs.
set(_pb_lt "${PB_LIBTORCH_DIR}")
foreach(_pb_file include/torch/script.h include/torch/csrc/api/include/torch/torch.h
                 lib/libtorch.so lib/libtorch_cpu.so lib/libc10.so)
  if(NOT EXISTS "${_pb_lt}/${_pb_file}")
    message(FATAL_ERROR "PB_LIBTORCH_DIR=${_pb_lt}: no ${_pb_file} (expected an unpacked "
                        "libtorch-cxx11-abi-shared-with-deps-*.zip from download.pytorch.org)")
  endif()
endforeach()
set(PB_LIBTORCH_VERSION "unknown")
if(EXISTS "${_pb_lt}/build-version")
  file(STRINGS "${_pb_lt}/build-version" PB_LIBTORCH_VERSION LIMIT_COUNT 1)
endif()
set(_pb_libs "${_pb_lt}/lib/libtorch.so" "${_pb_lt}/lib/libtorch_cpu.so" "${_pb_lt}/lib/libc10.so")
if(EXISTS "${_pb_lt}/lib/libtorch_cuda.so")
  # Nothing here calls libtorch_cuda by name: --no-as-needed keeps it on the link line, so its
  # static initialisers register the CUDA hooks and kernels when the process starts.
  list(APPEND _pb_libs "-Wl,--no-as-needed" "${_pb_lt}/lib/libtorch_cuda.so"
                       "${_pb_lt}/lib/libc10_cuda.so" "-Wl,--as-needed")
  set(PB_LIBTORCH_CUDA ON)
else()
  set(PB_LIBTORCH_CUDA OFF)
endif()
if(PB_REQUIRE_CUDA AND NOT PB_LIBTORCH_CUDA)
  message(FATAL_ERROR "PB_REQUIRE_CUDA: ${_pb_lt} (LibTorch ${PB_LIBTORCH_VERSION}) is a CPU-only "
                      "LibTorch (no lib/libtorch_cuda.so); a CUDA scorer needs a CUDA build such as "
                      "libtorch-cxx11-abi-shared-with-deps-1.13.1+cu117.zip")
endif()
add_library(torch INTERFACE IMPORTED)
target_link_libraries(torch INTERFACE ${_pb_libs} Threads::Threads ${CMAKE_DL_LIBS})
target_include_directories(torch INTERFACE "${_pb_lt}/include"
                                           "${_pb_lt}/include/torch/csrc/api/include")
# PyTorch's cxx11-ABI build, the ABI of Debian's gRPC, protobuf and abseil.
target_compile_definitions(torch INTERFACE _GLIBCXX_USE_CXX11_ABI=1)
target_link_options(torch INTERFACE "LINKER:-rpath,${_pb_lt}/lib")
message(STATUS "LibTorch ${PB_LIBTORCH_VERSION} from ${_pb_lt} (CUDA: ${PB_LIBTORCH_CUDA})")
