include(GoogleTest)

# Helpers shared by several suites: scratch folders, real peer tools, `paintbrush` service
# children, loopback HTTP scrapes, watching file opens; the gRPC health probes apart, for the
# suites with gRPC.
add_library(pb_test_support STATIC
  support/run_command.cc
  support/scratch_dir.cc
  support/open_watch.cc
  support/child_process.cc
  support/loopback.cc
  support/prometheus_text.cc
  support/replica_failover.cc
)
target_include_directories(pb_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pb_test_support PUBLIC GTest::gtest absl::strings absl::time)
target_compile_definitions(pb_test_support PRIVATE PB_BINARY_DIR="${PROJECT_BINARY_DIR}")
add_library(pb_test_support_grpc STATIC support/health_check.cc support/raw_call.cc)
target_link_libraries(pb_test_support_grpc PUBLIC pb_test_support absl::time
  PRIVATE pb_proto gRPC::grpc++ absl::status absl::synchronization)

# One test executable per folder; each folder links the library it tests.
function(pb_test_suite name folder)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cc)
  if(NOT sources)
    return()
  endif()
  file(GLOB helpers CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_util.cc)
  add_executable(${name} ${sources} ${helpers})
  target_link_libraries(${name} PRIVATE ${ARGN} pb_test_support GTest::gtest GTest::gmock GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    PB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    PB_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared"
    PB_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES LABELS ${folder})
endfunction()

pb_test_suite(common_tests common pb_common pb_metrics pb_grpc_server pb_structured_text pb_test_support_grpc
  prometheus-cpp::core)
pb_test_suite(geometry_tests geometry pb_geometry)
pb_test_suite(scorer_tests scorer pb_scorer)
pb_test_suite(torchscript_tests torchscript pb_scorer_torch pb_torch_placement torch)
pb_test_suite(model_tests model pb_model torch)
pb_test_suite(coordinator_tests coordinator pb_coordinator torch nlohmann_json::nlohmann_json)
pb_test_suite(job_store_tests job_store pb_job_store)
# The renderer service over loopback, against an in-process EditModel (the config's schema
# from pb_coordinator).
pb_test_suite(renderer_service_tests renderer_service pb_renderer_service pb_coordinator pb_thread_stack_fix
  pb_test_support_grpc)
if(TARGET renderer_service_tests)
  add_dependencies(renderer_service_tests paintbrush)
endif()
# Scorer service over loopback sockets; some tests run the real `paintbrush scorer`,
# a Python client and promtool against it.
pb_test_suite(service_tests service pb_scorer_service pb_thread_stack_fix nlohmann_json::nlohmann_json
  pb_test_support_grpc)
if(TARGET service_tests)
  add_dependencies(service_tests paintbrush)
endif()
# End-to-end tests run the real `paintbrush` binary and peers (gltf-validator, exrheader).
pb_test_suite(cli_tests cli pb_common pb_geometry nlohmann_json::nlohmann_json)
if(TARGET cli_tests)
  add_dependencies(cli_tests paintbrush)
endif()
# The tiny cascaded prior (data, training, backend, committed weights) and bench-edits; some
# tests run the real train-prior, sample-prior and bench-edits commands.
pb_test_suite(prior_tests prior pb_edit_benchmark pb_prior_training pb_prior_dataset pb_scorer_tiny pb_torch_placement pb_scorer_service pb_thread_stack_fix torch)
if(TARGET prior_tests)
  add_dependencies(prior_tests paintbrush)
endif()
# The distributed trainer as real processes (scorers, renderers, coordinator) on loopback.
pb_test_suite(distributed_tests distributed pb_proto gRPC::grpc++ nlohmann_json::nlohmann_json pb_test_support_grpc)
if(TARGET distributed_tests)
  add_dependencies(distributed_tests paintbrush)
endif()
# Bad input over every surface (docs in tests/bad_input/README.md): the CLI, EditService Submit,
# the renderer and the scorer, as real processes on loopback, one table of cases per surface. One
# ctest test per surface, not per case, so each starts its servers once.
file(GLOB pb_bad_input_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bad_input/*.cc)
add_executable(bad_input_tests ${pb_bad_input_sources} distributed/cluster_util.cc
  cli/cli_test_util.cc geometry/mesh_test_util.cc)
target_link_libraries(bad_input_tests PRIVATE pb_geometry pb_proto gRPC::grpc++
  nlohmann_json::nlohmann_json pb_test_support_grpc GTest::gtest GTest::gtest_main)
target_include_directories(bad_input_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(bad_input_tests PRIVATE PB_BINARY_DIR="${PROJECT_BINARY_DIR}")
add_dependencies(bad_input_tests paintbrush)
foreach(surface Cli Submit Renderer Scorer)
  string(TOLOWER ${surface} name)
  add_test(NAME bad_input_${name} COMMAND bad_input_tests --gtest_filter=${surface}/*)
  set_tests_properties(bad_input_${name} PROPERTIES LABELS bad_input TIMEOUT 600)
endforeach()
# Cases that are not refused may run (and are killed after 60 s, three at a time): room for that.
set_tests_properties(bad_input_cli PROPERTIES TIMEOUT 1500)

# TLS, mutual TLS and bearer tokens on every link: in-process servers on loopback with
# certificates the tests make with the openssl CLI, and the real processes.
pb_test_suite(security_tests security pb_coordinator_service pb_proto gRPC::grpc++)
if(TARGET security_tests)
  add_dependencies(security_tests paintbrush)
endif()
# The Kubernetes manifests (k8s/) and the Dockerfile, rendered with `kubectl kustomize` and
# checked against the schemas and the real binary; the self-test mutates copies to prove the
# checker fails on each kind of breakage. Both exit 77 (skipped) without kubectl or PyYAML/jsonschema.
set(pb_k8s_check /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/k8s/check_manifests.py
  --binary $<TARGET_FILE:paintbrush> --shared ${PROJECT_SOURCE_DIR}/../shared)
add_test(NAME k8s_manifests COMMAND ${pb_k8s_check})
add_test(NAME k8s_manifests_self_test COMMAND ${pb_k8s_check} --self-test)
set_tests_properties(k8s_manifests k8s_manifests_self_test PROPERTIES
  LABELS k8s SKIP_RETURN_CODE 77 TIMEOUT 300)
# The Grafana dashboard and the Prometheus scrape config (k8s/dashboards/) against the real
# processes, Debian's prometheus and promtool; the self-test proves the checker catches a misspelt
# metric, a wrong label, broken relabel rules and more. Both exit 77 (skipped) without
# prometheus or PyYAML.
set(pb_dashboards_check /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/dashboards/check_dashboards.py
  --binary $<TARGET_FILE:paintbrush> --shared ${PROJECT_SOURCE_DIR}/../shared)
add_test(NAME dashboards COMMAND ${pb_dashboards_check})
add_test(NAME dashboards_self_test COMMAND ${pb_dashboards_check} --self-test)
set_tests_properties(dashboards dashboards_self_test PROPERTIES
  LABELS dashboards SKIP_RETURN_CODE 77 TIMEOUT 300)
# Fuzz smoke: each libFuzzer harness of tests/fuzz replays its regression inputs, then fuzzes its
# seed corpus for 15 s (fixed seed); any sanitizer report fails. tools/test builds them into
# build-fuzz/ with clang first; skipped (77) where they are not built.
file(GLOB pb_fuzzers CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/*_fuzzer.cc)
foreach(harness ${pb_fuzzers})
  get_filename_component(name ${harness} NAME_WE)
  string(REGEX REPLACE "_fuzzer$" "" name ${name})
  add_test(NAME fuzz_${name} COMMAND ${PROJECT_SOURCE_DIR}/tools/fuzz --no-build --seconds 15 --seed 1 ${name})
  set_tests_properties(fuzz_${name} PROPERTIES LABELS fuzz SKIP_RETURN_CODE 77 TIMEOUT 180)
endforeach()
