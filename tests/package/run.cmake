# ctest `package_consumer`: the documented package, end to end.
#  1. configures the search core with the `package` preset (plain -march=x86-64) into CORE (kept between
#     runs, so a rerun only rebuilds what changed) and builds it;
#  2. installs it into WORK/install and checks the install: a static library and no object files, only
#     the public headers under include/posebench/ (with version.h), no AVX instruction outside the
#     functions that run-time dispatch guards, and an exported target that gives a consumer no warning,
#     -march or -fopenmp flag, no Eigen, and no source-tree path;
#  3. configures and builds tests/package/consumer against the install, checks its compile line the same
#     way, and runs it under POSEBENCH_SIMD=scalar and under the best path, which must agree.
# cmake -DSOURCE_DIR=... -DCORE=... -DWORK=... -P run.cmake
file(REMOVE_RECURSE ${WORK})
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  set(out "${out}" PARENT_SCOPE)
endfunction()
function(forbid file)
  file(READ ${file} text)
  foreach(bad ${ARGN})
    string(FIND "${text}" "${bad}" at)
    if(NOT at EQUAL -1)
      message(FATAL_ERROR "${file} passes '${bad}' on to consumers")
    endif()
  endforeach()
endfunction()

run(${CMAKE_COMMAND} --preset package -S ${SOURCE_DIR} -B ${CORE})
run(${CMAKE_COMMAND} --build ${CORE} --target posebench_search -j2)
run(${CMAKE_COMMAND} --install ${CORE} --component search --prefix ${WORK}/install)
set(inst ${WORK}/install)

file(GLOB_RECURSE objects ${inst}/*.o)
if(objects OR NOT EXISTS ${inst}/lib/libposebench_search.a)
  message(FATAL_ERROR "want lib/libposebench_search.a and no object files; got ${objects}")
endif()
file(GLOB headers RELATIVE ${inst}/include/posebench ${inst}/include/posebench/*)
list(SORT headers)
if(NOT headers STREQUAL "index.h;recall.h;registry.h;saved.h;version.h")
  message(FATAL_ERROR "installed headers: ${headers} (want the public ones only)")
endif()
file(GLOB_RECURSE any_headers RELATIVE ${inst} ${inst}/*.h)
list(LENGTH any_headers nh)
if(NOT nh EQUAL 5)
  message(FATAL_ERROR "headers installed outside include/posebench/: ${any_headers}")
endif()
file(STRINGS ${inst}/lib/cmake/posebench/posebenchConfig.cmake arch REGEX "set\\(posebench_ARCH")
if(NOT arch MATCHES "\"x86-64\"")
  message(FATAL_ERROR "the package preset did not build for plain x86-64: ${arch}")
endif()
# Any x86-64 CPU: AVX (VEX/EVEX-encoded) instructions only in functions named for their path, which run
# only after the CPU said it has it (search/simd.cpp, search/stream.cpp).
find_program(OBJDUMP objdump)
if(OBJDUMP)
  run(bash ${CMAKE_CURRENT_LIST_DIR}/check_isa.sh ${inst}/lib/libposebench_search.a)
  if(NOT out STREQUAL "")
    message(FATAL_ERROR "AVX instructions outside the dispatched kernels, in:\n${out}")
  endif()
endif()
file(GLOB_RECURSE targets ${inst}/lib/cmake/posebench/posebenchTargets*.cmake)
foreach(f ${targets})
  forbid(${f} "-march" "-Wall" "-Wextra" "-fopenmp" "posebench_flags" "Eigen" "eigen3" "${SOURCE_DIR}")
endforeach()

run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/package/consumer -B ${WORK}/build -G Ninja
    -DCMAKE_PREFIX_PATH=${inst} -DCMAKE_BUILD_TYPE=Release -DCMAKE_EXPORT_COMPILE_COMMANDS=ON)
run(${CMAKE_COMMAND} --build ${WORK}/build)
forbid(${WORK}/build/compile_commands.json "-fopenmp" "eigen3" "-march" "-I${SOURCE_DIR}" "-isystem ${SOURCE_DIR}")
run(${CMAKE_COMMAND} -E env POSEBENCH_SIMD=scalar ${WORK}/build/consumer)
message("POSEBENCH_SIMD=scalar: ${out}")
string(REGEX MATCH "digest [0-9a-f]+" scalar "${out}")
run(${CMAKE_COMMAND} -E env --unset=POSEBENCH_SIMD ${WORK}/build/consumer)
message("best path: ${out}")
string(REGEX MATCH "digest [0-9a-f]+" best "${out}")
if(NOT scalar OR NOT scalar STREQUAL best)
  message(FATAL_ERROR "the scalar path answered otherwise than the best one (${scalar} vs ${best})")
endif()
