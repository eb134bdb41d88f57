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
# ON: only the search core and the data layer (no peers, ODE, HDF5, CLI): the `package` preset and the
# Python module build (python/pyproject.toml) need nothing else.
option(POSEBENCH_SEARCH_ONLY "Build only the search core and the data layer" OFF)
option(POSEBENCH_PYTHON "Build the Python module (python/; scikit-build-core sets this)" OFF)
option(POSEBENCH_INSTALL "Install rules for the posebench::search CMake package" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(PosebenchOptions)
include(PosebenchDependencies)
if(POSEBENCH_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)  # the static libraries go into the extension module
endif()

add_subdirectory(datasets_tools)
add_subdirectory(search)
if(NOT POSEBENCH_SEARCH_ONLY)
  add_subdirectory(bench)
endif()
if(POSEBENCH_PYTHON)
  add_subdirectory(python)
endif()
include(PosebenchPackage)

if(POSEBENCH_BUILD_TESTS AND NOT POSEBENCH_SEARCH_ONLY)
  enable_testing()
  add_subdirectory(tests)
  if(NOT POSEBENCH_SANITIZE)
    # A project outside the tree builds against the `package` preset's install (plain x86-64) and
    # searches with it, on the scalar path and the best one (tests/package/run.cmake). That build is
    # never sanitized, so the sanitized trees skip it rather than build the same package twice.
    add_test(NAME package_consumer COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
             -DCORE=${CMAKE_BINARY_DIR}/package-test/core -DWORK=${CMAKE_BINARY_DIR}/package-test/work
             -P ${PROJECT_SOURCE_DIR}/tests/package/run.cmake)
    set_tests_properties(package_consumer PROPERTIES TIMEOUT 900)
  endif()
  # The stream suite once more on the scalar path (search/stream.cpp's portable inner loops, what a CPU
  # without AVX2 runs); the default run takes the best path.
  add_test(NAME search_stream_scalar COMMAND test_search_stream WORKING_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  set_tests_properties(search_stream_scalar PROPERTIES ENVIRONMENT POSEBENCH_SIMD=scalar TIMEOUT 900)
endif()
if(POSEBENCH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
