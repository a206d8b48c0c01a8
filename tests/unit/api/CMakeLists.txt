add_executable(deltamap_api_tests backup_test.cc build_claim_test.cc build_pool_test.cc crash_test.cc disk_full_test.cc hardening_test.cc map_store_test.cc rest_test.cc session_test.cc session_filter_test.cc stage_test.cc
               spec_test.cc group_rest_test.cc succession_test.cc traverse_build_test.cc vector_records_test.cc wire_test.cc)
# The internal headers of api/src, for the tests of its pure pieces.
target_include_directories(deltamap_api_tests PRIVATE ${PROJECT_SOURCE_DIR}/api/src)
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
find_package(RocksDB CONFIG REQUIRED)  # disk_full_test wraps RocksDB's file system
find_package(yaml-cpp 0.7 CONFIG REQUIRED)  # spec_test reads docs/openapi.yaml
target_link_libraries(deltamap_api_tests PRIVATE deltamap_api deltamap_storage nlohmann_json::nlohmann_json yaml-cpp RocksDB::rocksdb-shared
                      GTest::gtest_main)
target_compile_definitions(deltamap_api_tests PRIVATE DELTAMAP_OPENAPI="${PROJECT_SOURCE_DIR}/docs/openapi.yaml")
gtest_discover_tests(deltamap_api_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "-CrashChild.*" PROPERTIES TIMEOUT 600)

# The stages' steady state without allocations: its own binary, as it
# replaces the global operator new.
add_executable(deltamap_stage_alloc_tests stage_alloc_test.cc)
target_include_directories(deltamap_stage_alloc_tests PRIVATE ${PROJECT_SOURCE_DIR}/api/src)
target_link_libraries(deltamap_stage_alloc_tests PRIVATE deltamap_api deltamap_storage GTest::gtest_main)
gtest_discover_tests(deltamap_stage_alloc_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
