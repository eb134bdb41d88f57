"""The HTML report loads in headless Chromium (Debian's chromium) with every image and no console message;
a screenshot is saved as a test artifact (in the pytest tmp dir and in build/report-tests/)."""

import os
import re
import shutil
import subprocess

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000"]

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")


def run_chromium(args, tmp_path):
    profile = tmp_path / "chromium-profile"
    profile.mkdir(exist_ok=True)
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True, text=True,
                          timeout=120)


def test_html_loads_without_errors(built, tmp_path):
    index = built["out"] / "index.html"
    url = index.resolve().as_uri()
    html = index.read_text()
    assert not re.search(r"(src|href)=\"(https?:)?//", html), "the report must not reference external URLs"
    p = run_chromium(["--dump-dom", url], tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    dom = p.stdout
    n_images = sum(1 for f in built["figures"].values())
    # set by the report's load handler: every <img> decoded (naturalWidth > 0)
    assert f'data-images="{n_images}"' in dom, dom[:500]
    assert 'data-broken-images="0"' in dom
    for heading in ("Accuracy vs latency", "The seed's trade-off", "Scaling with database size",
                    "Transition quality vs search latency", "Pictures of transitions", "Environment and datasets"):
        assert heading in dom
    console = [l for l in p.stderr.splitlines() if ":CONSOLE" in l]
    assert console == [], console

    shot = tmp_path / "screenshot.png"
    p = run_chromium([f"--screenshot={shot}", "--window-size=1280,6000", url], tmp_path)
    assert p.returncode == 0 and shot.is_file() and shot.stat().st_size > 10000, p.stderr[-2000:]
    artifacts = os.path.join(REPO, "build", "report-tests")
    os.makedirs(artifacts, exist_ok=True)
    shutil.copy(shot, os.path.join(artifacts, "screenshot.png"))
    print(f"screenshot: {shot} (copy in {artifacts})")


def test_broken_image_is_detected(built, tmp_path):
    """The check above is real: with one image removed the page reports it."""
    out = tmp_path / "copy"
    shutil.copytree(built["out"], out)
    (out / "transitions_vs_latency.png").unlink()
    p = run_chromium(["--dump-dom", (out / "index.html").resolve().as_uri()], tmp_path)
    assert 'data-broken-images="1"' in p.stdout
    assert "Missing images (keep them beside index.html): transitions_vs_latency.png" in p.stdout
