# Flags of every translation unit in the fuzz build (PB_FUZZ): libFuzzer's coverage hooks, ASan,
# and UBSan that aborts on the first report so that libFuzzer keeps the input as a crash.
# Assertions stay on; line tables suffice for symbolized stacks.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PB_FUZZ needs clang's libFuzzer: configure with "
                      "-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ (tools/fuzz does)")
endif()
set(CMAKE_C_FLAGS_RELEASE "-O1 -gline-tables-only")
set(CMAKE_CXX_FLAGS_RELEASE "-O1 -gline-tables-only")
set(pb_sanitizers -fsanitize=address,undefined -fno-sanitize-recover=undefined)
add_compile_options(${pb_sanitizers} -fsanitize=fuzzer-no-link -fno-omit-frame-pointer)
add_link_options(${pb_sanitizers})
