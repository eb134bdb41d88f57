# ctest `package_consumer`: installs the search core from BUILD_DIR into WORK/install (component
# "search"), checks that the exported target carries no warning or -march flags and no source-tree
# paths, configures and builds tests/package/consumer against it and runs it.
# cmake -DBUILD_DIR=... -DWORK=... -DSOURCE_DIR=... -DGENERATOR=... -DCXX=... -DLINK_FLAGS=... -P run.cmake
file(REMOVE_RECURSE ${WORK})
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  message("${out}")
endfunction()
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --component search --prefix ${WORK}/install)
file(GLOB_RECURSE targets ${WORK}/install/*/posebenchTargets*.cmake)
if(NOT targets)
  message(FATAL_ERROR "no posebenchTargets.cmake under ${WORK}/install")
endif()
foreach(f ${targets})
  file(READ ${f} text)
  foreach(bad "-march" "-Wall" "-Wextra" "posebench_flags" "${SOURCE_DIR}")
    string(FIND "${text}" "${bad}" at)
    if(NOT at EQUAL -1)
      message(FATAL_ERROR "${f} exports '${bad}' to consumers")
    endif()
  endforeach()
endforeach()
if(NOT EXISTS ${WORK}/install/include/posebench/search/index.h)
  message(FATAL_ERROR "headers not installed under ${WORK}/install/include/posebench/search")
endif()
run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/package/consumer -B ${WORK}/build -G ${GENERATOR}
    -DCMAKE_CXX_COMPILER=${CXX} -DCMAKE_PREFIX_PATH=${WORK}/install -DCMAKE_BUILD_TYPE=Release
    "-DCMAKE_EXE_LINKER_FLAGS=${LINK_FLAGS}")
run(${CMAKE_COMMAND} --build ${WORK}/build)
run(${WORK}/build/consumer)
