# libFuzzer targets, one per tests/fuzz/fuzz_<name>.cpp, built by the `fuzz` preset (clang, libFuzzer,
# ASan + UBSan over every posebench library, so coverage feedback reaches into the readers) and run by
# `make fuzz` (tests/fuzz/run.sh). Seed corpora: tests/fuzz/corpus/<name without fuzz_>/ (text inputs),
# and for the binary formats (saved indexes, HDF5) and joint maps the valid files each target writes at
# start (fuzz_common.h, POSEBENCH_FUZZ_SEEDS).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "POSEBENCH_FUZZ needs clang (libFuzzer); configure with the `fuzz` preset")
endif()

file(GLOB POSEBENCH_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
add_custom_target(posebench_fuzz)
foreach(src ${POSEBENCH_FUZZ_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  set(extra_sources "")
  if(name STREQUAL "fuzz_config")
    set(libs "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_harness>")
  elseif(name STREQUAL "fuzz_spec" OR name MATCHES "^fuzz_saved_")  # every registered method, ours and the peers'
    set(libs "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_peers>")
  elseif(name STREQUAL "fuzz_hdf5_import")  # the import's reader, without the CLI around it
    set(libs posebench_data HDF5::HDF5)
    set(extra_sources ${CMAKE_SOURCE_DIR}/bench/cli/ann_file.cpp)
  else()
    set(libs posebench_data)
  endif()
  add_executable(${name} ${src} ${extra_sources})
  target_link_libraries(${name} PRIVATE ${libs})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  add_dependencies(posebench_fuzz ${name})
endforeach()
