# Benchmarks: built by default, never run by ctest. See docs/performance.md.
foreach(b bench_flann bench_pca)
  add_executable(${b} ${b}.cc)
  target_link_libraries(${b} PRIVATE deltamap_index)
endforeach()
add_executable(bench_store bench_store.cc)
target_link_libraries(bench_store PRIVATE deltamap_api)
add_executable(bench_load bench_load.cc)
target_link_libraries(bench_load PRIVATE deltamap_index deltamap_clients_online Threads::Threads)
