# Compiler flags shared by every posebench target, through the interface target posebench_flags.
add_library(posebench_flags INTERFACE)
target_compile_options(posebench_flags INTERFACE -Wall -Wextra)
if(POSEBENCH_NATIVE)
  target_compile_options(posebench_flags INTERFACE -march=native)
endif()
if(POSEBENCH_SANITIZE)
  target_compile_options(posebench_flags INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(posebench_flags INTERFACE -fsanitize=address,undefined)
endif()
if(POSEBENCH_FUZZ)
  # Coverage instrumentation for libFuzzer in every library; only the fuzz targets link its main.
  target_compile_options(posebench_flags INTERFACE -fsanitize=fuzzer-no-link)
endif()
# Recorded in every result file so a figure can be traced to the build that produced it.
target_compile_definitions(posebench_flags INTERFACE
  POSEBENCH_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  POSEBENCH_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
  POSEBENCH_CXX_COMPILER="${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}"
  POSEBENCH_NATIVE_TUNED=$<BOOL:${POSEBENCH_NATIVE}>
  POSEBENCH_SANITIZED=$<BOOL:${POSEBENCH_SANITIZE}>)
# GCC 12 reports two known false positives on correct code: -Wrestrict inside std::string concatenation
# (GCC PR 105329) and -Wmaybe-uninitialized inside the AVX-512 intrinsics Eigen uses (GCC PR 105593).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  target_compile_options(posebench_flags INTERFACE -Wno-restrict -Wno-maybe-uninitialized)
endif()
