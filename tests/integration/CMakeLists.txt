find_package(Boost 1.74 REQUIRED)
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
add_executable(deltamap_integration_tests server_test.cc)
target_link_libraries(deltamap_integration_tests PRIVATE deltamap_server Boost::headers nlohmann_json::nlohmann_json
                      GTest::gtest_main Threads::Threads)
gtest_discover_tests(deltamap_integration_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The deltamapd binary itself, as an operator starts and stops it.
add_executable(deltamap_daemon_tests daemon_test.cc)
target_link_libraries(deltamap_daemon_tests PRIVATE deltamap_clients_online deltamap_index GTest::gtest_main)
target_compile_definitions(deltamap_daemon_tests PRIVATE DELTAMAP_SERVER_BIN="$<TARGET_FILE:deltamapd>")
add_dependencies(deltamap_daemon_tests deltamapd)
gtest_discover_tests(deltamap_daemon_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# 50 SIGKILLs of the real deltamapd across uploads, builds and sessions.
add_executable(deltamap_kill_tests kill_test.cc)
target_link_libraries(deltamap_kill_tests PRIVATE deltamap_clients_online deltamap_api_wire deltamap_index GTest::gtest_main)
target_compile_definitions(deltamap_kill_tests PRIVATE DELTAMAP_SERVER_BIN="$<TARGET_FILE:deltamapd>")
add_dependencies(deltamap_kill_tests deltamapd)
gtest_discover_tests(deltamap_kill_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)

# A full disk for real: a tmpfs as --data-dir (needs root to mount).
add_executable(deltamap_disk_full_tests disk_full_test.cc)
target_link_libraries(deltamap_disk_full_tests PRIVATE deltamap_clients_online deltamap_index GTest::gtest_main)
target_compile_definitions(deltamap_disk_full_tests PRIVATE DELTAMAP_SERVER_BIN="$<TARGET_FILE:deltamapd>")
add_dependencies(deltamap_disk_full_tests deltamapd)
gtest_discover_tests(deltamap_disk_full_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
