"""Shared by the sharding and launcher tests: the posebench binary, a private cache, and comparisons of a
merged folder with an unsharded one (every field but timings, hosts and the shard bookkeeping).

The binary is $POSEBENCH_BINARY, else build/release/posebench (`make test` builds it first)."""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
BINARY = Path(os.environ.get("POSEBENCH_BINARY", REPO / "build" / "release" / "posebench")).absolute()

# Fields that measure time (or memory growth, which depends on the allocator's history), not results.
# Also the cost counters' bytes touched (distinct 64-byte lines): they depend on where the allocator put the
# index in memory, which differs between processes.
TIMING = re.compile(r"latency|qps|speedup|cycles|cache_misses|instructions|rss|cpu_share|wall|combine_us|(^|_)build_s$"
                    r"|^(cost|oracle)_\w*bytes")


@pytest.fixture(scope="session")
def env(tmp_path_factory):
    """The environment every posebench process of these tests runs with: a private cache."""
    e = dict(os.environ)
    e["POSEBENCH_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    for k in [k for k in e if k.startswith("SLURM_") or k in ("JOB_COMPLETION_INDEX", "POSEBENCH_SHARD_COUNT")]:
        del e[k]  # a test run inside a Slurm job must not shard the unsharded reference runs
    return e


def posebench(env, *args, extra_env=None, check=True):
    assert BINARY.exists(), f"posebench CLI not found at {BINARY}: build it (make build) or set POSEBENCH_BINARY"
    e = dict(env)
    e.update(extra_env or {})
    r = subprocess.run([str(BINARY), *map(str, args)], env=e, capture_output=True, text=True)
    if check:
        assert r.returncode == 0, f"posebench {' '.join(map(str, args))} exited {r.returncode}:\n{r.stderr[-3000:]}"
    return r


def without_timing(value):
    """A JSON value with every timing field dropped, at any depth. ANN's index size is measured too: as
    the growth of glibc's heap while ANN builds (bench/peers/ann.cpp), which depends on the heap's history."""
    if isinstance(value, dict):
        measured_size = str(value.get("library", "")) == "ann"
        return {k: without_timing(v) for k, v in value.items()
                if not TIMING.search(k) and k != "latency_us.npy" and not (measured_size and k == "index_bytes")}
    if isinstance(value, list):
        return [without_timing(v) for v in value]
    return value


def run_files(folder: Path) -> dict[str, dict]:
    """A results folder's run files by name, each without timings, host and start time."""
    out = {}
    for f in sorted((folder / "runs").glob("*.json")):
        doc = json.loads(f.read_text())
        doc.get("environment", {}).pop("hostname", None)
        doc.get("environment", {}).pop("started_utc", None)
        out[f.name] = without_timing(doc)
    return out


def assert_same_runs(merged: Path, single: Path) -> None:
    a, b = run_files(merged), run_files(single)
    assert sorted(a) == sorted(b), "the merged folder holds other run files than the unsharded run"
    assert len(a) > 0
    for name in a:
        for key in sorted(set(a[name]) | set(b[name])):
            if key == "records":
                ra, rb = a[name].get(key, []), b[name].get(key, [])
                assert len(ra) == len(rb), f"{name}: {len(ra)} records merged, {len(rb)} unsharded"
                for i, (x, y) in enumerate(zip(ra, rb)):
                    for field in sorted(set(x) | set(y)):
                        assert x.get(field) == y.get(field), \
                            f"{name}: record {i} field {field}: {x.get(field)!r} merged, {y.get(field)!r} unsharded"
            assert a[name].get(key) == b[name].get(key), f"{name}: field {key} differs between merged and unsharded"
