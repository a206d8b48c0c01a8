add_executable(deltamap_clients_tests pipeline_test.cc cli_test.cc store_cli_test.cc convert_test.cc)
target_link_libraries(deltamap_clients_tests PRIVATE deltamap_clients deltamap_api GTest::gtest_main
                                                     PkgConfig::STB)  # convert_test writes its images with stb
target_compile_definitions(deltamap_clients_tests PRIVATE DELTAMAP_CLI="$<TARGET_FILE:deltamap>"
                                                          DELTAMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(deltamap_clients_tests deltamap)
gtest_discover_tests(deltamap_clients_tests DISCOVERY_TIMEOUT 60)

# Online commands against a real deltamapd process.
add_executable(deltamap_online_cli_tests online_cli_test.cc plots_test.cc)
target_link_libraries(deltamap_online_cli_tests PRIVATE deltamap_clients deltamap_clients_online GTest::gtest_main)
target_compile_definitions(deltamap_online_cli_tests PRIVATE DELTAMAP_CLI="$<TARGET_FILE:deltamap>"
                           DELTAMAP_SERVER_BIN="$<TARGET_FILE:deltamapd>")
add_dependencies(deltamap_online_cli_tests deltamap deltamapd)
gtest_discover_tests(deltamap_online_cli_tests DISCOVERY_TIMEOUT 60)

# The Python client as users install it: pip into a new venv, its tests run
# from outside the repository against a real deltamapd, with Debian's numpy
# (deploy/setup.sh installs python3-venv, python3-wheel and python3-numpy).
add_test(NAME python_client
         COMMAND bash ${PROJECT_SOURCE_DIR}/tests/python/venv_test.sh $<TARGET_FILE:deltamapd> ${PROJECT_SOURCE_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/python_client)
set_tests_properties(python_client PROPERTIES TIMEOUT 300)

# The curl evaluation script against a live server on a small synthetic map.
add_test(NAME curl_evaluation
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/curl_eval_test.sh $<TARGET_FILE:deltamapd> $<TARGET_FILE:deltamap>
                 ${PROJECT_SOURCE_DIR}/clients/curl/evaluate.sh)
set_tests_properties(curl_evaluation PROPERTIES TIMEOUT 300)

# The README's quick start, its two blocks run as written (port aside).
add_test(NAME quickstart COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/quickstart_test.sh ${PROJECT_SOURCE_DIR}/README.md
                                 ${PROJECT_BINARY_DIR})
set_tests_properties(quickstart PROPERTIES TIMEOUT 240)
