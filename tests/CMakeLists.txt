include(GoogleTest)
add_subdirectory(unit/index)
add_subdirectory(unit/storage)
add_subdirectory(unit/api)
add_subdirectory(cli)
add_subdirectory(integration)
if(DELTAMAP_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# Function and file sizes of the product code (Universal Ctags, python3).
find_program(DELTAMAP_CTAGS NAMES ctags-universal ctags REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME product_code_sizes COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/lint/check_sizes.py ${PROJECT_SOURCE_DIR})
