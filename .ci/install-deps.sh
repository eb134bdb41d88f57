#!/usr/bin/env bash
# Installs whatever posebench needs and is missing; does nothing when all is there (idempotent).
#   Debian packages (apt-get, as root or via sudo) and a project virtualenv (.venv) for the report tools.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

packages=(
  build-essential cmake ninja-build pkg-config git xz-utils
  libeigen3-dev libflann-dev liblz4-dev libnanoflann-dev libbenchmark-dev libgtest-dev libode-dev
  libann-dev libfaiss-dev libhnswlib-dev libopenblas-dev libhdf5-dev
  nlohmann-json3-dev libcli11-dev
  # chromium + chromium-driver: the report's browser tests (selenium drives Debian's driver; nothing is downloaded);
  # python3-dev + pybind11-dev: the Python bindings (python/)
  python3 python3-venv python3-dev pybind11-dev chromium chromium-driver
  # make fuzz: clang with libFuzzer. Debian's clang only recommends the compiler-rt runtimes
  # (libclang_rt.fuzzer / asan / ubsan), and recommends are not installed here, so they are named;
  # libomp-dev is clang's OpenMP (the search core and the data tools use OpenMP).
  clang libclang-rt-14-dev libomp-dev
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "install-deps: installing ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

venv="${POSEBENCH_VENV:-$here/.venv}"
req="$here/reports/requirements.txt"
stamp="$venv/.requirements.sha256"
if [ ! -x "$venv/bin/python" ]; then
  echo "install-deps: creating $venv"
  python3 -m venv "$venv"
fi
# pip_requirements FILE STAMP: installs FILE's pinned packages into the virtualenv unless STAMP holds its sha256.
pip_requirements() {
  local file="$1" stamp="$2" want
  want="$(sha256sum "$file" | cut -d' ' -f1)"
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "install-deps: installing Python packages from ${file#"$here"/}"
    "$venv/bin/pip" install -q --disable-pip-version-check -r "$file"
    echo "$want" > "$stamp"
  fi
}
pip_requirements "$req" "$stamp"

# The cluster launcher (python -m posebench_cluster, docs/cluster.md): Dask distributed from its pinned
# requirements, and python/cluster on the virtualenv's path (a .pth file) rather than in the posebench wheel,
# which holds no binary for the launcher to drive.
pip_requirements "$here/python/cluster/requirements.txt" "$venv/.cluster-requirements.sha256"
site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
[ "$(cat "$site/posebench-cluster.pth" 2>/dev/null)" = "$here/python/cluster" ] || echo "$here/python/cluster" > "$site/posebench-cluster.pth"

# The posebench Python module (pyproject.toml at the root, python/, docs/python.md): built with the
# pinned scikit-build-core against Debian's cmake and pybind11 (no build isolation), into build/python
# (kept, so a rebuild compiles only what changed). Reinstalled only when a source it is built from
# changed: the C++ core, the peers' adapters and the one harness header the module reads its k cap from.
pip_requirements "$here/python/requirements-build.txt" "$venv/.posebench-build.sha256"
pstamp="$venv/.posebench-module.sha256"
pwant="$(cd "$here" && find pyproject.toml CMakeLists.txt cmake search datasets_tools bench/peers bench/harness/config.h python -type f \
           -not -path 'python/tests/*' -not -path 'python/cluster/*' -not -name '*.pyc' | LC_ALL=C sort | xargs sha256sum | sha256sum | cut -d' ' -f1)"
if [ ! -f "$pstamp" ] || [ "$(cat "$pstamp")" != "$pwant" ]; then
  echo "install-deps: building and installing the posebench Python module (python/)"
  # At most two compile jobs, like `make build` (ninja would start one per core and two more).
  CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-2}" \
    "$venv/bin/pip" install -q --disable-pip-version-check --no-build-isolation "$here"
  echo "$pwant" > "$pstamp"
fi
