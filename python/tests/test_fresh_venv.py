"""Issue 35's done-when check: the built wheel in a fresh virtualenv with no checkout on its path imports,
has __version__, and searches numpy arrays with kdtree, hnswlib(M=16) and faiss-ivf (.ci/check-wheel.sh,
which asserts each method's recall against brute force)."""
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(shutil.which("python3") is None, reason="no python3 to make a virtualenv with")
def test_wheel_installs_and_searches_in_a_fresh_virtualenv():
    run = subprocess.run(["bash", str(REPO / ".ci" / "check-wheel.sh")], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "hnswlib(M=16): recall@10" in run.stdout and "faiss-ivf: recall@10" in run.stdout
    assert "check-wheel: the wheel installs and searches" in run.stdout
