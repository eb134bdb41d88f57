#!/usr/bin/env bash
# Lists the functions of a library that use AVX (VEX/EVEX-encoded) instructions without being named for
# their SIMD path (…avx2…, …avx512…): code that would stop with SIGILL on an x86-64 CPU without AVX,
# where the dispatched kernels (search/simd.cpp, search/stream.cpp) are never called.
# tests/package/run.cmake fails when this prints anything.
set -euo pipefail
objdump -d --no-show-raw-insn "$1" | awk '
  /^[0-9a-f]+ <.*>:$/ { fn = $2; next }
  /\t(v[a-z0-9]+ |.*%[yz]mm)/ && fn !~ /avx2|avx512/ { bad[fn] = 1 }
  END { for (f in bad) print f }'
