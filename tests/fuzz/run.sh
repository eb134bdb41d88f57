#!/usr/bin/env bash
# Runs every libFuzzer target of a `fuzz` preset build for SECONDS each, FUZZ_JOBS at a time (default 2,
# one per core: each target is one process), and prints one line per target, in target order:
# "TARGET: E executions, C crashes". Exits 1 if any target crashed.
#   tests/fuzz/run.sh BUILD_DIR SECONDS
# Each target starts from its committed seed corpus (tests/fuzz/corpus/<target>/, read only, when there is
# one), the seeds it writes itself at start into BUILD_DIR/fuzz-work/<target>/seeds/ (valid binary files
# made by the code under test: POSEBENCH_FUZZ_SEEDS, fuzz_common.h), and the inputs it found in earlier
# runs (BUILD_DIR/fuzz-work/<target>/corpus/, kept between runs). A finding is
# saved as BUILD_DIR/fuzz-work/<target>/crash-* (or leak-, timeout-, oom-); reproduce it with
#   BUILD_DIR/fuzz/fuzz_<target> FILE
set -uo pipefail
build="${1:?usage: run.sh BUILD_DIR SECONDS}"
seconds="${2:?usage: run.sh BUILD_DIR SECONDS}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

# Sanitizer reports abort the process so libFuzzer saves the input. Allocations the allocator cannot
# serve come back as std::bad_alloc (which the targets tolerate for now, see fuzz_common.h) instead of
# an ASan abort; libFuzzer's own malloc limit is raised to match, while its RSS limit still catches
# inputs that really make a reader use gigabytes.
export ASAN_OPTIONS="${ASAN_OPTIONS:-allocator_may_return_null=1:detect_leaks=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"

jobs="${FUZZ_JOBS:-2}"
failed=0
shopt -s nullglob
targets=("$build"/fuzz/fuzz_*)
if ((${#targets[@]} == 0)); then
  echo "run.sh: no fuzz targets in $build/fuzz (build the 'fuzz' preset first)" >&2
  exit 2
fi
# One target: fuzz it, then write its report lines to WORK/report (printed in order once all finished).
fuzz_one() {
  local bin="$1" target seeds work rc execs crashes findings corpora
  target="$(basename "$bin")"
  target="${target#fuzz_}"
  seeds="$here/corpus/$target"
  work="$build/fuzz-work/$target"
  rm -rf "$work/seeds"
  mkdir -p "$work/corpus" "$work/seeds"
  rm -f "$work"/crash-* "$work"/leak-* "$work"/timeout-* "$work"/oom-* "$work/report"
  corpora=("$work/corpus" "$work/seeds")
  [ -d "$seeds" ] && corpora+=("$seeds")
  POSEBENCH_FUZZ_SEEDS="$work/seeds" "$bin" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -malloc_limit_mb=1000000 -print_final_stats=1 -artifact_prefix="$work/" "${corpora[@]}" >"$work/log" 2>&1
  rc=$?
  execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$work/log" | tail -1)"
  findings=("$work"/crash-* "$work"/leak-* "$work"/timeout-* "$work"/oom-*)
  crashes=${#findings[@]}
  if ((rc != 0 && crashes == 0)); then crashes=1; fi  # died without saving an input: still a failure
  {
    echo "$target: ${execs:-0} executions, $crashes crashes"
    if ((crashes > 0)); then
      for f in "${findings[@]}"; do echo "  input: $f"; done
      grep -m1 -E "ERROR: |runtime error:|undocumented exception" "$work/log" | sed 's/^/  /'
      echo "  log: $work/log"
    fi
  } >"$work/report"
  ((crashes == 0))
}

running=0
for bin in "${targets[@]}"; do
  [ -x "$bin" ] || continue
  fuzz_one "$bin" &
  running=$((running + 1))
  if ((running >= jobs)); then
    wait -n || failed=1
    running=$((running - 1))
  fi
done
while ((running > 0)); do
  wait -n || failed=1
  running=$((running - 1))
done
for bin in "${targets[@]}"; do
  [ -x "$bin" ] || continue
  target="$(basename "$bin")"
  cat "$build/fuzz-work/${target#fuzz_}/report" 2>/dev/null || { echo "${target#fuzz_}: no report"; failed=1; }
done
exit $failed
