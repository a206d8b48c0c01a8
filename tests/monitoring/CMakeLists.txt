# The monitoring files of deploy/monitoring against Debian's Prometheus 2.42
# (deploy/setup.sh installs it): the alert rules checked and unit-tested by
# promtool, and a real Prometheus scraping a real deltamapd.
find_program(DELTAMAP_PROMTOOL promtool REQUIRED)
find_program(DELTAMAP_PROMETHEUS prometheus REQUIRED)
set(monitoring ${PROJECT_SOURCE_DIR}/deploy/monitoring)
add_test(NAME promtool_check_rules COMMAND ${DELTAMAP_PROMTOOL} check rules ${monitoring}/alerts.yml)
add_test(NAME promtool_test_rules COMMAND ${DELTAMAP_PROMTOOL} test rules alerts_test.yml WORKING_DIRECTORY ${monitoring})
add_test(NAME promtool_check_config COMMAND ${DELTAMAP_PROMTOOL} check config ${monitoring}/prometheus.yml)
add_test(NAME prometheus_scrape
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/prometheus_scrape_test.py $<TARGET_FILE:deltamapd>
                 $<TARGET_FILE:deltamap> ${PROJECT_SOURCE_DIR})
set_tests_properties(prometheus_scrape PROPERTIES TIMEOUT 240)
