add_executable(deltamap_clients_tests pipeline_test.cc cli_test.cc store_cli_test.cc)
target_link_libraries(deltamap_clients_tests PRIVATE deltamap_clients deltamap_api GTest::gtest_main)
target_compile_definitions(deltamap_clients_tests PRIVATE DELTAMAP_CLI="$<TARGET_FILE:deltamap>")
add_dependencies(deltamap_clients_tests deltamap)
gtest_discover_tests(deltamap_clients_tests DISCOVERY_TIMEOUT 60)

# Online commands against a real deltamapd process.
add_executable(deltamap_online_cli_tests online_cli_test.cc)
target_link_libraries(deltamap_online_cli_tests PRIVATE deltamap_clients deltamap_clients_online GTest::gtest_main)
target_compile_definitions(deltamap_online_cli_tests PRIVATE DELTAMAP_CLI="$<TARGET_FILE:deltamap>"
                           DELTAMAP_SERVER_BIN="$<TARGET_FILE:deltamapd>")
add_dependencies(deltamap_online_cli_tests deltamap deltamapd)
gtest_discover_tests(deltamap_online_cli_tests DISCOVERY_TIMEOUT 60)

# The Python client against a real deltamapd, with Debian's python3
# (deploy/setup.sh installs it; a missing interpreter fails the configure
# rather than silently dropping the test).
if(EXISTS /usr/bin/python3 AND NOT Python3_EXECUTABLE)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME python_client
         COMMAND ${Python3_EXECUTABLE} -m unittest -v test_client
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(python_client PROPERTIES
                     ENVIRONMENT "DELTAMAP_BIN=$<TARGET_FILE:deltamapd>;PYTHONPATH=${PROJECT_SOURCE_DIR}/clients/python"
                     TIMEOUT 300)

# The curl evaluation script against a live server on a small synthetic map.
add_test(NAME curl_evaluation
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/curl_eval_test.sh $<TARGET_FILE:deltamapd> $<TARGET_FILE:deltamap>
                 ${PROJECT_SOURCE_DIR}/clients/curl/evaluate.sh)
set_tests_properties(curl_evaluation PROPERTIES TIMEOUT 300)
