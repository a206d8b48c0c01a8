# The web console in Debian's headless Chromium against a real deltamapd
# (deploy/setup.sh installs chromium); writes a screenshot into the build tree.
find_program(DELTAMAP_CHROMIUM chromium REQUIRED)
add_test(NAME web_console
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/console_test.py $<TARGET_FILE:deltamapd>
                 $<TARGET_FILE:deltamap> ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(web_console PROPERTIES TIMEOUT 420)
