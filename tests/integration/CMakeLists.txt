find_package(Boost 1.74 REQUIRED)
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
add_executable(deltamap_integration_tests server_test.cc)
target_link_libraries(deltamap_integration_tests PRIVATE deltamap_server Boost::headers nlohmann_json::nlohmann_json
                      GTest::gtest_main Threads::Threads)
gtest_discover_tests(deltamap_integration_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
