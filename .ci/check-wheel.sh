#!/usr/bin/env bash
# Issue 35's done-when check of the Python package, as a user with no checkout would meet it: the wheel,
# installed into a fresh virtualenv outside the repository, imports, has a version, and searches a numpy
# array with our methods and the peers (hnswlib, FAISS). python/tests/test_fresh_venv.py runs it in
# `make test`; by hand: bash .ci/check-wheel.sh [--sdist]
#   --sdist  also builds the sdist and installs THAT into a second fresh virtualenv (a full compile of
#            the C++ core and the peers from the unpacked sdist, with build isolation: minutes, so not
#            part of `make test`).
# The wheel is built from the kept build dir (build/python), so after .ci/install-deps.sh it compiles
# nothing. numpy comes from the package registry (or pip's cache).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${POSEBENCH_VENV:-$here/.venv}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
export CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-2}"

"$venv/bin/pip" wheel -q --disable-pip-version-check --no-deps --no-build-isolation "$here" -w "$work/dist"

check() {  # check VENV: searches with the posebench installed there, from a folder outside the checkout
  (cd "$work" && "$1/bin/python" -I - "$here" <<'PY'
import sys
from pathlib import Path

import numpy as np
import posebench

checkout = Path(sys.argv[1]).resolve()
where = Path(posebench.__file__).resolve()
assert checkout not in where.parents, f"posebench imported from the checkout: {where}"
assert not any(Path(p or ".").resolve() == checkout for p in sys.path), "the checkout is on sys.path"
print("posebench", posebench.__version__, "from", where.parent)
# Clustered points, as poses are (5000: enough to train faiss-ivf's 128 lists without a warning).
rng = np.random.default_rng(0)
centres = 3 * rng.standard_normal((40, 32))
X = (centres[rng.integers(0, 40, 5000)] + rng.standard_normal((5000, 32))).astype(np.float32)
Q = X[:50] + 0.01 * rng.standard_normal((50, 32)).astype(np.float32)
brute = posebench.Index("brute")
brute.build(X)
want, _ = brute.search(Q, k=10)
# Recall floors below what these methods reach here (observed: 1.0 for all three).
for spec, floor in [("kdtree", 1.0), ("hnswlib(M=16)", 0.9), ("faiss-ivf", 0.7)]:
    idx = posebench.Index(spec)
    idx.build(X)
    ids, dists = idx.search(Q, k=10)
    assert ids.shape == (50, 10) and dists.dtype == np.float32 and len(idx) == 5000
    assert (ids[:, 0] == np.arange(50)).mean() >= floor, spec  # each query's own row is its nearest
    r = np.mean([len(set(a) & set(b)) / 10 for a, b in zip(ids, want)])
    assert r >= floor, (spec, r)
    print(f"  {spec}: recall@10 {r:.3f}")
PY
  )
}

python3 -m venv "$work/wheel-venv"
"$work/wheel-venv/bin/pip" install -q --disable-pip-version-check "$work"/dist/posebench-*.whl
check "$work/wheel-venv"
echo "check-wheel: the wheel installs and searches in a fresh virtualenv"

if [ "${1:-}" = "--sdist" ]; then
  (cd "$here" && "$venv/bin/python" -c "from scikit_build_core.build import build_sdist; print(build_sdist('$work/sdist'))")
  python3 -m venv "$work/sdist-venv"
  "$work/sdist-venv/bin/pip" install -q --disable-pip-version-check "$work"/sdist/posebench-*.tar.gz
  check "$work/sdist-venv"
  echo "check-wheel: the sdist builds, installs and searches in a fresh virtualenv"
fi
