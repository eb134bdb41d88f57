# bench/: everything that runs methods side by side. One library per folder, so a change in one
# area never stops another area's tests from building.
#   peers/     adapters for FLANN, nanoflann, ANN, FAISS, hnswlib (their types stay in these files)
#   harness/   `posebench run`: configs, metrics, result files, the CI gate
#   pipeline/  the hybrid ODE ragdoll <-> mocap pipeline and transition scoring
#   cli/       the `posebench` executable; each file registers its own subcommands
#   micro/     Google Benchmark suites for the inner loops
# Methods and peers register themselves from static initialisers, so their archives are linked whole.

function(posebench_folder_library name folder)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cpp)
  if(srcs)
    add_library(${name} STATIC ${srcs})
    target_include_directories(${name} PUBLIC ${CMAKE_SOURCE_DIR})
    target_link_libraries(${name} PUBLIC ${ARGN})
  else()  # a folder still being written: keep the target so dependants configure
    add_library(${name} INTERFACE)
    target_link_libraries(${name} INTERFACE ${ARGN})
  endif()
endfunction()

posebench_folder_library(posebench_peers peers
  "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_search>"
  flann::flann_cpp nanoflann::nanoflann faiss ANN::ANN hnswlib::hnswlib)
posebench_folder_library(posebench_pipeline pipeline
  "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_search>" posebench_data PkgConfig::ODE)
posebench_folder_library(posebench_harness harness
  "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_peers>" posebench_data Threads::Threads)

# Everything, for the CLI and the micro-benchmarks.
add_library(posebench_all INTERFACE)
target_link_libraries(posebench_all INTERFACE
  "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_harness>" "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_pipeline>"
  CLI11::CLI11)

file(GLOB POSEBENCH_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(posebench ${POSEBENCH_CLI_SOURCES})
# HDF5 only here: `posebench export` (cli/export.cpp) is its one user.
target_link_libraries(posebench PRIVATE posebench_all HDF5::HDF5)
# Unity build in two batches (one per core): every CLI file includes CLI11, whose header-only validators
# are compiled again in each translation unit (most of a CLI file's compile time, three times more under
# the sanitizers); a batch compiles them once. __COUNTER__ (command.h) keeps registrations apart.
set_target_properties(posebench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}
                      UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 6)

if(POSEBENCH_BUILD_MICROBENCH)
  file(GLOB POSEBENCH_MICRO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/micro/*.cpp)
  if(POSEBENCH_MICRO_SOURCES)
    add_executable(posebench_micro ${POSEBENCH_MICRO_SOURCES})
    # main() is in micro/queries.cpp: it registers the registry-derived benchmarks first.
    target_link_libraries(posebench_micro PRIVATE posebench_all benchmark::benchmark)
    set_target_properties(posebench_micro PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  endif()
endif()
