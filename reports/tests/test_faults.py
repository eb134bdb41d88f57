"""Fault injection on the real `python -m reports` process (ctest label "faults"; docs/faults.md).

It is killed with SIGKILL at every durable write (POSEBENCH_CRASH_AT) and after seeded delays, and
hits a full disk (POSEBENCH_FAIL_WRITE_AT). After each kill nothing half-written is in place (every
picture is a whole PNG, a page only with its figures.json), and a new build reproduces the
uninterrupted build's figures.json.
"""

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import pytest

from .conftest import FIXTURE

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
RUNS = ["cmu__brute.json", "cmu__bbd_leaf-8.json", "cmu__decoupled_sub-kdtree.json"]


def report(results, out, crash_at=0, fail_at=0, kill_after=None):
    env = dict(os.environ, POSEBENCH_CRASH_AT=str(crash_at or ""), POSEBENCH_FAIL_WRITE_AT=str(fail_at or ""),
               MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-m", "reports", str(results), "--out", str(out), "-q"], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        log, _ = p.communicate(timeout=kill_after)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
        log, _ = p.communicate()
    return p.returncode, log


def whole_png(path):
    with open(path, "rb") as f:
        data = f.read()
    return data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82")


def check_in_place(out):
    """Whatever a killed build left under a real name is whole."""
    if not os.path.isdir(out):
        return
    names = os.listdir(out)
    for n in names:
        if n.endswith(".png") and ".tmp-" not in n:
            assert whole_png(os.path.join(out, n)), f"half-written picture {n}"
        if n == "figures.json":
            with open(os.path.join(out, n)) as f:
                json.load(f)
    if "index.html" in names:  # written last: everything it points at is there
        with open(os.path.join(out, "figures.json")) as f:
            for fig in json.load(f)["figures"]:
                if fig.get("file"):
                    assert os.path.exists(os.path.join(out, fig["file"])), fig["file"]
        assert "report.md" in names


def build_outputs(out):
    with open(os.path.join(out, "figures.json")) as f:
        figures = json.load(f)
    files = sorted(n for n in os.listdir(out) if ".tmp-" not in n)
    temps = [n for n in os.listdir(out) if ".tmp-" in n]
    return figures, files, temps


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A few run files of the fixture (a small report builds in seconds) and its uninterrupted build."""
    root = tmp_path_factory.mktemp("faults")
    results = root / "results"
    os.makedirs(results / "runs")
    for r in RUNS:
        shutil.copy(os.path.join(FIXTURE, "runs", r), results / "runs" / r)
    t0 = time.monotonic()
    code, log = report(results, root / "ref")
    assert code == 0, log
    return {"root": root, "results": results, "ref": build_outputs(root / "ref"), "seconds": time.monotonic() - t0}


def test_killed_at_every_write_then_rebuilt(small):
    kills = 0
    for n in range(1, 50):
        out = small["root"] / f"crash-{n}"
        code, log = report(small["results"], out, crash_at=n)
        if code == 0:
            break
        assert code == -signal.SIGKILL, log
        kills += 1
        check_in_place(out)
        assert "index.html" not in os.listdir(out) or n > len(small["ref"][1])
        code, log = report(small["results"], out)
        assert code == 0, log
        assert build_outputs(out) == small["ref"], f"crash at write {n}"
    assert kills >= 6  # the pictures, figures.json, report.md, index.html
    small["crash_kills"] = kills


def test_killed_at_seeded_times(small):
    rng = random.Random(4242)
    out = small["root"] / "timed"
    kills = 0
    # One folder for all of them: each build starts from what the last kill left. A delay can outlast a
    # build on a busy machine, so draw until 13 kills have landed.
    for _ in range(60):
        if kills >= 13:
            break
        delay = rng.uniform(0.1, max(0.3, 0.8 * small["seconds"]))  # most land before the end
        code, _ = report(small["results"], out, kill_after=delay)
        kills += code == -signal.SIGKILL
        check_in_place(out)
    code, log = report(small["results"], out)
    assert code == 0, log
    assert build_outputs(out) == small["ref"]
    assert kills + small.get("crash_kills", 7) >= 20


def test_full_disk_names_the_path_and_leaves_no_temporary(small):
    n_writes = len([f for f in small["ref"][1] if f.endswith((".png", ".gif"))]) + 3
    for n in (1, n_writes - 2, n_writes):  # a picture, figures.json, index.html
        out = small["root"] / f"full-{n}"
        code, log = report(small["results"], out, fail_at=n)
        assert code != 0
        assert "No space left on device" in log, log
        assert str(out) in log, log
        assert [x for x in os.listdir(out) if ".tmp-" in x] == []
        assert "index.html" not in os.listdir(out)
        check_in_place(out)
