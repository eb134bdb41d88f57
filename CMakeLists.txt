cmake_minimum_required(VERSION 3.25)
project(posebench VERSION 0.1.0 LANGUAGES C CXX)

# Release by default: every figure posebench reports is a speed figure.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# OFF: a portable build (-march=${POSEBENCH_ARCH}, x86-64-v3 by default, see PosebenchOptions.cmake).
# The distance kernels pick AVX-512 / AVX2 / scalar at run time (search/simd.h), so the hot loops are
# fast either way; ON adds -march=native for everything else (and for header-only peers that choose
# SIMD at compile time), at the cost of a binary that runs only on CPUs like this one and code that
# differs from machine to machine.
option(POSEBENCH_NATIVE "Tune all code for this CPU (-march=native)" OFF)
option(POSEBENCH_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(POSEBENCH_BUILD_TESTS "Build the GoogleTest suites" ON)
option(POSEBENCH_BUILD_MICROBENCH "Build the Google Benchmark suites" ON)
option(POSEBENCH_FUZZ "Build the libFuzzer targets in tests/fuzz (clang; the `fuzz` preset)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(PosebenchOptions)
include(PosebenchDependencies)

add_subdirectory(datasets_tools)
add_subdirectory(search)
add_subdirectory(bench)

if(POSEBENCH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(POSEBENCH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
