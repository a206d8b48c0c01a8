add_executable(deltamap_api_tests map_store_test.cc crash_test.cc rest_test.cc session_test.cc)
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
target_link_libraries(deltamap_api_tests PRIVATE deltamap_api nlohmann_json::nlohmann_json GTest::gtest_main)
gtest_discover_tests(deltamap_api_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "-CrashChild.*" PROPERTIES TIMEOUT 600)
