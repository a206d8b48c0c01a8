# libFuzzer targets (clang only; DELTAMAP_FUZZ=ON). Each is also a ctest test
# that runs the target for DELTAMAP_FUZZ_SECONDS from its committed corpus
# (tests/fuzz/corpus/<target>), writing new inputs to a scratch directory so
# the source tree is never touched. Longer runs:
#   build-asan/tests/fuzz/fuzz_rest -max_total_time=3600 /tmp/new tests/fuzz/corpus/fuzz_rest
set(DELTAMAP_FUZZ_SECONDS 30 CACHE STRING "Seconds each fuzz target runs under ctest")

# deltamap_fuzz_target(name LIBS lib... [FLAGS libFuzzer-flag...])
function(deltamap_fuzz_target name)
  cmake_parse_arguments(F "" "" "LIBS;FLAGS" ${ARGN})
  list(JOIN F_FLAGS " " flags)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${F_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set(scratch ${CMAKE_CURRENT_BINARY_DIR}/scratch/${name})
  add_test(NAME ${name}
           COMMAND sh -c "rm -rf '${scratch}' && mkdir -p '${scratch}' && exec \"$0\" -max_total_time=${DELTAMAP_FUZZ_SECONDS} -timeout=10 -rss_limit_mb=4096 -max_len=65536 -print_final_stats=1 ${flags} -artifact_prefix='${scratch}/' '${scratch}' '${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}'"
                   $<TARGET_FILE:${name}>)
  set_tests_properties(${name} PROPERTIES TIMEOUT 600 LABELS fuzz)
endfunction()

deltamap_fuzz_target(fuzz_npy LIBS deltamap_index)
deltamap_fuzz_target(fuzz_wire LIBS deltamap_api_wire)
deltamap_fuzz_target(fuzz_body LIBS deltamap_api)
target_include_directories(fuzz_body PRIVATE ${PROJECT_SOURCE_DIR}/api/src)
# The REST world (a store, build threads) lives for the whole run, so
# per-input leak checks would only see it; ASan still checks every access.
deltamap_fuzz_target(fuzz_rest LIBS deltamap_api deltamap_storage FLAGS -detect_leaks=0)
# The connection layer: raw bytes into a real HttpServer on loopback.
deltamap_fuzz_target(fuzz_http LIBS deltamap_server deltamap_api deltamap_storage FLAGS -detect_leaks=0)
