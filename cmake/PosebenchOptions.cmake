# Compiler flags shared by every posebench target, through the interface target posebench_flags.
add_library(posebench_flags INTERFACE)
target_compile_options(posebench_flags INTERFACE -Wall -Wextra)
# The code around the distance kernels (which choose their SIMD path at run time, search/simd.h) is
# built for POSEBENCH_ARCH: by default the AVX2 era's x86-64-v3 (Haswell / Zen and later). It has FMA,
# so the compiler contracts a*b+c in scalar code as it did under -march=native, and code sensitive to
# that (the ragdoll's marginal balance, test data drawn through std::normal_distribution) computes
# what it did before; plain x86-64 changes those results. POSEBENCH_ARCH=x86-64 runs on any x86-64;
# POSEBENCH_NATIVE=ON tunes everything for this CPU.
set(POSEBENCH_ARCH "x86-64-v3" CACHE STRING "-march for non-native x86-64 builds (x86-64, x86-64-v2, x86-64-v3, ...)")
if(POSEBENCH_NATIVE)
  target_compile_options(posebench_flags INTERFACE -march=native)
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$" AND POSEBENCH_ARCH)
  target_compile_options(posebench_flags INTERFACE -march=${POSEBENCH_ARCH})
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
