include(GoogleTest)
add_subdirectory(unit/index)
add_subdirectory(unit/storage)
add_subdirectory(unit/api)
add_subdirectory(cli)
add_subdirectory(integration)
if(DELTAMAP_FUZZ)
  add_subdirectory(fuzz)
endif()
if(DELTAMAP_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# Function and file sizes of the product code (Universal Ctags, python3).
find_program(DELTAMAP_CTAGS NAMES ctags-universal ctags REQUIRED)
if(EXISTS /usr/bin/python3 AND NOT Python3_EXECUTABLE)
  set(Python3_EXECUTABLE /usr/bin/python3)  # Debian's, with python3-numpy and python3-venv
endif()
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_subdirectory(monitoring)
add_subdirectory(ui)
add_subdirectory(cluster)
add_subdirectory(deploy)

# The systemd unit's hardening: systemd-analyze rates its exposure 0-10;
# above 2.0 fails (deploy/setup.sh installs systemd for the tool).
find_program(DELTAMAP_SYSTEMD_ANALYZE systemd-analyze REQUIRED)
add_test(NAME systemd_unit_security
         COMMAND ${DELTAMAP_SYSTEMD_ANALYZE} security --offline=true --threshold=20
                 ${PROJECT_SOURCE_DIR}/deploy/deltamapd.service)
add_test(NAME product_code_sizes COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/lint/check_sizes.py ${PROJECT_SOURCE_DIR})
