#!/usr/bin/env bash
# `make gate` and `.ci/run` treat the gate's exit codes as docs/cli.md says: a regression (3) is measured
# and compared once more and fails CI when it repeats; any other failure (1, 2) fails at once without
# re-measuring; success passes. The gate's run and comparison are stand-ins that count their calls and
# exit with the codes given, so the Makefile's own recipe is what is tested. Usage: make_gate_retry.sh REPO
set -u
repo="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
cat > cmp.sh <<'SH'
#!/bin/sh
n=$(cat cmp-calls 2>/dev/null || echo 0); n=$((n + 1)); echo $n > cmp-calls
set -- $CODES; shift $((n - 1)); exit ${1:-0}
SH
printf '#!/bin/sh\necho run >> run-calls\n' > run.sh
chmod +x cmp.sh run.sh
failures=0
# codes the comparisons exit with; whether make must pass; comparisons and runs it must make
check() {
  rm -f cmp-calls run-calls
  CODES="$1" make -s -f "$repo/Makefile" -o build gate GATE_RUN="$tmp/run.sh" GATE_CMP="$tmp/cmp.sh" >log 2>&1
  local rc=$? cmps runs
  cmps=$(cat cmp-calls 2>/dev/null || echo 0)
  runs=$(wc -l < run-calls 2>/dev/null || echo 0)
  local ok=pass; [ $rc -eq 0 ] || ok=fail
  if [ "$ok" != "$2" ] || [ "$cmps" -ne "$3" ] || [ "$runs" -ne "$4" ]; then
    echo "FAIL: gate codes '$1': make ${ok}ed (want $2), $cmps comparison(s) (want $3), $runs run(s) (want $4)"
    cat log
    failures=$((failures + 1))
  fi
}
check "0" pass 1 1      # no regression
check "3 0" pass 2 2    # a burst of load: measured again, passes
check "3 3" fail 2 2    # a real regression fails both times
check "1" fail 1 1      # could not compare: final, not re-measured
check "2" fail 1 1      # usage error: final
# CI runs `make gate` under `set -e` and does not swallow its status.
grep -q '^set -euo pipefail' "$repo/.ci/run" || { echo "FAIL: .ci/run does not stop on a failed command"; failures=$((failures + 1)); }
grep -qx 'make gate' "$repo/.ci/run" || { echo "FAIL: .ci/run does not run 'make gate' as a plain command"; failures=$((failures + 1)); }
[ $failures -eq 0 ] && echo "make gate: exit codes handled as documented"
exit $((failures > 0))
