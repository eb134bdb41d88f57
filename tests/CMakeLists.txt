# One GoogleTest executable per tests/test_<area>_*.cpp, every TEST registered with CTest.
# The area prefix picks the library it links, so one area's tests build without the others':
#   test_data_*     -> datasets_tools (+ search) test_search_*   -> search (+ data, for real-data tests)
#   test_peers_*    -> bench/peers             test_harness_*  -> bench/harness (+ peers)
#   test_pipeline_* -> bench/pipeline          test_cli_*      -> everything
include(GoogleTest)
file(GLOB POSEBENCH_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${POSEBENCH_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX MATCH "^test_([a-z]+)" _ ${name})
  set(area ${CMAKE_MATCH_1})
  if(area STREQUAL "data")
    set(libs posebench_data posebench_search)  # the search core only for exact ground truth (search/brute.h)
  elseif(area STREQUAL "search")
    set(libs "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_search>" posebench_data)
  elseif(area STREQUAL "peers")
    set(libs "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_peers>" posebench_data)
  elseif(area STREQUAL "harness")
    set(libs "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_harness>")
  elseif(area STREQUAL "pipeline")
    set(libs "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_pipeline>")
  else()
    set(libs posebench_all)
  endif()
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ${libs} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE POSEBENCH_TEST_FIXTURES="${CMAKE_CURRENT_SOURCE_DIR}/fixtures")
  if(area STREQUAL "cli")
    # Runs the real binary: it must be built first.
    add_dependencies(${name} posebench)
    target_compile_definitions(${name} PRIVATE POSEBENCH_BINARY="$<TARGET_FILE:posebench>")
  endif()
  if(name STREQUAL "test_cli_data")
    target_link_libraries(${name} PRIVATE HDF5::HDF5)  # writes ann-benchmarks files to import
  endif()
  if(name STREQUAL "test_cli_faults")
    # Label "faults": `ctest -L faults` runs them alone.
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 LABELS faults)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
  endif()
endforeach()

# The report's fault tests (killed and full-disk `python -m reports`), with the project virtualenv.
# Pure Python (no posebench binary): the sanitizer build would only run it a second time.
set(POSEBENCH_VENV_PYTHON ${CMAKE_SOURCE_DIR}/.venv/bin/python)
if(EXISTS ${POSEBENCH_VENV_PYTHON} AND NOT POSEBENCH_SANITIZE)
  add_test(NAME report_faults COMMAND ${POSEBENCH_VENV_PYTHON} -m pytest -q -p no:cacheprovider
           reports/tests/test_faults.py WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
  # The longest single test: a high COST starts it first, so it overlaps the others under -j2 (with no
  # cost data yet, as on a fresh CI checkout, CTest would run it last and alone).
  set_tests_properties(report_faults PROPERTIES LABELS faults TIMEOUT 600 COST 10000)
endif()

# Shards that merge exactly and the Dask launcher (python/cluster, docs/cluster.md): pytest driving the
# real binary (the release build's; the sanitizer build would only run the same processes slower). Each
# takes a minute or two: a high COST starts them early, so they overlap the C++ suites under -j2.
if(EXISTS ${POSEBENCH_VENV_PYTHON} AND NOT POSEBENCH_SANITIZE AND TARGET posebench)
  foreach(suite sharding launcher)
    add_test(NAME cluster_${suite} COMMAND ${POSEBENCH_VENV_PYTHON} -m pytest -q -p no:cacheprovider
             python/cluster/tests/test_${suite}.py WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
    set_tests_properties(cluster_${suite} PROPERTIES TIMEOUT 900 COST 5000
                         ENVIRONMENT "POSEBENCH_BINARY=$<TARGET_FILE:posebench>")
  endforeach()
endif()

# `make gate`'s handling of the gate's exit codes (docs/cli.md), with stand-ins for the run and the comparison.
if(NOT POSEBENCH_SANITIZE)
  add_test(NAME make_gate_retry COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/make_gate_retry.sh ${CMAKE_SOURCE_DIR})
  set_tests_properties(make_gate_retry PROPERTIES TIMEOUT 60)
endif()
