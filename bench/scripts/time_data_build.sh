#!/usr/bin/env bash
# Times `posebench data build` for the cmu and bandai databases (the issue's targets on this 2-core
# machine: cmu < 10 s for 36k source frames, bandai < 2 min for 385k frames after the one-time unpack).
# Builds go to a scratch --out folder, so the cache's databases are untouched; the Bandai archive is
# unpacked into the cache first (timed separately) if it is not there yet.
#
# Usage: bench/scripts/time_data_build.sh [path/to/posebench] [datasets...]
#   default binary: $POSEBENCH_BIN, else build/release/posebench; default datasets: cmu bandai
# Env: POSEBENCH_DATA (data dir), POSEBENCH_CACHE (cache dir), as for posebench itself.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
bin="${1:-${POSEBENCH_BIN:-$root/build/release/posebench}}"
shift || true
datasets=("$@")
[ ${#datasets[@]} -eq 0 ] && datasets=(cmu bandai)
[ -x "$bin" ] || { echo "time_data_build.sh: no posebench binary at $bin (build it, or pass its path)" >&2; exit 1; }
out="$(mktemp -d "${TMPDIR:-/tmp}/posebench-time-data.XXXXXX")"
trap 'rm -rf "$out"' EXIT
py="$root/.venv/bin/python"

cache="${POSEBENCH_CACHE:-$HOME/.cache/posebench}"
for name in "${datasets[@]}"; do
  if [ "$name" = bandai ] || [ "$name" = all ]; then
    if [ ! -f "$cache/bandai_namco_2/.unpacked.json" ]; then
      echo "== one-time unpack of the Bandai archive (not part of the build time)"
      start=$(date +%s.%N)
      # A tiny build of bandai would parse 2,902 clips; the unpack happens on the first bandai build, so time
      # that build apart and call it the unpack + first build.
      "$bin" -q data build bandai --out "$out/unpack" --heldout-queries 1 --perturbed-queries 1 >/dev/null
      end=$(date +%s.%N)
      printf 'unpack + first bandai build: %.1f s\n' "$(echo "$end - $start" | bc)"
    fi
  fi
  echo "== posebench data build $name"
  start=$(date +%s.%N)
  "$bin" -q data build "$name" --out "$out/$name"
  end=$(date +%s.%N)
  secs=$(echo "$end - $start" | bc)
  printf '%s: %.2f s wall\n' "$name" "$secs"
  if [ -x "$py" ]; then
    "$py" - "$out/$name" <<'PY'
import json, sys
import numpy as np
d = sys.argv[1]
m = json.load(open(d + "/manifest.json"))
f = np.load(d + "/features.npy")
fr = np.load(d + "/frames.npy")
assert f.dtype == np.float32 and f.flags["C_CONTIGUOUS"] and f.shape == (m["n"], m["dim"]), f.shape
assert fr.dtype == np.int32 and fr.shape == (m["n"], 2)
s = m["stats"]
print(f"  numpy: features {f.shape} {f.dtype}, frames {fr.shape}; clips {s['clips_total']} "
      f"(base {s['clips_base']}, heldout {s['clips_heldout']}, skipped {s['clips_skipped']}); "
      f"source frames {s['source_frames']}, resampled {s['resampled_frames']}; "
      f"build_seconds (in-process) {m['build_seconds']:.2f}")
PY
  fi
done
