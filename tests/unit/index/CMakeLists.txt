add_executable(deltamap_index_tests
  descriptors_test.cc
  eval_test.cc
  gemm_test.cc
  map_space_test.cc
  npy_test.cc
  pca_test.cc
  search_test.cc
  seq_filter_test.cc
  sparse_filter_test.cc
  seqmatch_test.cc
  stress_test.cc)
target_link_libraries(deltamap_index_tests PRIVATE deltamap_index GTest::gtest_main)
target_include_directories(deltamap_index_tests PRIVATE ${PROJECT_SOURCE_DIR}/index/src)  # gemm.h (internal)
gtest_discover_tests(deltamap_index_tests DISCOVERY_TIMEOUT 60)
