# Benchmarks (Google Benchmark); timings live here, never in tests.
file(GLOB pb_bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)
foreach(src ${pb_bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE pb_coordinator pb_model pb_geometry pb_scorer pb_common benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE PB_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
endforeach()
# The scorer service benchmark starts in-process servers (and metrics endpoints).
if(TARGET scorer_bench)
  target_link_libraries(scorer_bench PRIVATE pb_scorer_service pb_scorer_torch pb_scorer_tiny pb_thread_stack_fix)
endif()
