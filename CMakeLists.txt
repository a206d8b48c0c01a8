cmake_minimum_required(VERSION 3.20)
project(deltamap VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DELTAMAP_BUILD_TESTS "Build the GoogleTest suites" ON)
option(DELTAMAP_BUILD_BENCHMARKS "Build the benchmarks under tests/bench" ON)
option(DELTAMAP_WERROR "Treat warnings as errors" OFF)
option(DELTAMAP_NATIVE "Compile everything with -march=native (not portable)" OFF)
option(DELTAMAP_AVX2_KERNELS "Build the runtime-dispatched AVX2/FMA GEMM kernel" ON)
option(DELTAMAP_FUZZ "Build the libFuzzer targets of tests/fuzz (clang; instruments everything for coverage)" OFF)
set(DELTAMAP_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined (empty = none)")

add_compile_options(-Wall -Wextra -Wpedantic)
if(DELTAMAP_WERROR)
  add_compile_options(-Werror)
endif()
if(DELTAMAP_SANITIZE)
  # Every undefined-behaviour report fails the test that triggered it. The
  # vptr check is off: it misreads Boost.System 1.74's error categories
  # ("does not point to an object of type error_category") on every
  # comparison of an Asio error code.
  # Line tables are all a sanitizer report needs (file:line per frame); full
  # debug information and -O3 made this build take twice as long (http_server.cc
  # 69 s at -O3 -g, 41 s at -O1 with line tables, clang-14). -O1 is also the
  # level AddressSanitizer's documentation recommends.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    set(DELTAMAP_SANITIZE_DEBUG -gline-tables-only)
  else()
    set(DELTAMAP_SANITIZE_DEBUG -g1)
  endif()
  string(REGEX REPLACE "-O[0-9s]" "-O1" CMAKE_CXX_FLAGS_RELEASE "${CMAKE_CXX_FLAGS_RELEASE}")
  add_compile_options(-fsanitize=${DELTAMAP_SANITIZE} -fno-sanitize=vptr -fno-omit-frame-pointer
                      -fno-sanitize-recover=all ${DELTAMAP_SANITIZE_DEBUG})
  add_link_options(-fsanitize=${DELTAMAP_SANITIZE})
  if(DELTAMAP_SANITIZE MATCHES "address")
    add_compile_definitions(DELTAMAP_ASAN=1)  # the same test with gcc and clang
  endif()
endif()
if(DELTAMAP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "DELTAMAP_FUZZ needs clang (libFuzzer), e.g. CXX=clang++-14")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(DELTAMAP_NATIVE)
  add_compile_options(-march=native)
endif()

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 CONFIG REQUIRED)
find_package(flann CONFIG REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)

add_subdirectory(index)
add_subdirectory(storage)
add_subdirectory(api)
add_subdirectory(server)
add_subdirectory(clients)

if(DELTAMAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest CONFIG REQUIRED)
  add_subdirectory(tests)
endif()
