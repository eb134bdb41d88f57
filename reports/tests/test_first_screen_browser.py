"""index.html in a real browser at 1400 × 900 (Debian's chromium through chromium-driver, as
test_interactive_browser.py): the first screen, without scrolling, holds the answer table of every dataset;
in a report built from what `make bench` alone writes, the sections not run appear only in the one collapsed
line, on index.html and interactive.html alike; the QPS-vs-recall pictures load. Screenshot:
build/report-tests/first-screen.png.
"""

import json
import os
import shutil

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service

from reports import interactive
from reports.build import build_report

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ARTIFACTS = os.path.join(REPO, "build", "report-tests")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
WIDTH, HEIGHT = 1400, 900

pytestmark = pytest.mark.skipif(CHROMIUM is None or DRIVER is None,
                                reason="chromium or chromedriver missing (apt-get install chromium chromium-driver)")


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("chromium")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-extensions", f"--window-size={WIDTH},{HEIGHT}",
              f"--user-data-dir={tmp / 'chromium-profile'}", "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost"):
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service(executable_path=DRIVER, log_output=str(tmp / "chromedriver.log")),
                         options=opts)
    # The viewport itself is 1400 × 900, whatever the window decorations take.
    d.execute_cdp_cmd("Emulation.setDeviceMetricsOverride",
                      {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False})
    d.set_page_load_timeout(120)
    try:
        yield d
    finally:
        d.quit()


@pytest.fixture(scope="module")
def bench_only(tmp_path_factory):
    """The fixture reduced to what `make bench` writes: no scaling, stream, index-cache or push runs."""
    from reports.tests.conftest import FIXTURE
    root = tmp_path_factory.mktemp("bench-only")
    src = root / "results"
    shutil.copytree(FIXTURE, src)
    (src / "runs" / "scaling__cmu.json").unlink()
    shutil.rmtree(src / "pushes")
    for p in (src / "runs").glob("stream-*"):
        p.unlink()
    p = src / "runs" / "cmu__faiss-hnsw_M-16.json"
    doc = json.loads(p.read_text())
    for r in doc["records"]:
        r.pop("index_source", None)
    p.write_text(json.dumps(doc))
    out = root / "out"
    result = build_report(str(src), str(out), log=lambda *a: None)
    return {"out": out, "result": result}


def visible_answer(d):
    return d.execute_script("""
        const tables = [...document.querySelectorAll('#answer table.answer')];
        return {scrollY: window.scrollY, innerHeight: window.innerHeight, innerWidth: window.innerWidth,
                tables: tables.map(t => {const r = t.getBoundingClientRect();
                  return {top: r.top, bottom: r.bottom, right: r.right,
                          winners: [...t.querySelectorAll('tbody td:nth-child(3)')].map(c => c.textContent),
                          title: t.closest('.tablewrap').previousElementSibling.textContent};})};""")


def test_first_screen_holds_the_answer_table_of_every_dataset(browser, built, tmp_path):
    browser.get((built["out"] / "index.html").resolve().as_uri())
    v = visible_answer(browser)
    assert v["innerHeight"] == HEIGHT and v["innerWidth"] == WIDTH and v["scrollY"] == 0
    assert [t["title"].split(" ")[0] for t in v["tables"]] == ["bandai", "cmu"]
    for t in v["tables"]:
        assert 0 <= t["top"] and t["bottom"] <= HEIGHT, t          # whole table on the first screen
        assert t["right"] <= WIDTH, t
        assert len(t["winners"]) == 6 and all(w.startswith("★ ") for w in t["winners"]), t
    # the first row of cmu: hnswlib at recall >= 0.9 (test_answer.py has the numbers)
    assert v["tables"][1]["winners"][0].startswith("★ hnswlib")
    # hover: the full spec
    title = browser.execute_script(
        "return document.querySelectorAll('#answer table.answer')[1].querySelector('tbody td:nth-child(3)').title")
    assert title.startswith("hnswlib(M=16; ef=10)")
    os.makedirs(ARTIFACTS, exist_ok=True)
    shot = tmp_path / "first-screen.png"
    shot.write_bytes(browser.get_screenshot_as_png())
    shutil.copy(shot, os.path.join(ARTIFACTS, "first-screen.png"))


def test_sections_not_run_appear_only_in_the_collapsed_line(browser, bench_only):
    collapsed = bench_only["result"]["collapsed"]
    assert {c["id"] for c in collapsed} == {"scaling", "streams", "motion-matching", "saved", "pushes"}
    browser.get((bench_only["out"] / "index.html").resolve().as_uri())
    state = browser.execute_script("""
        const line = document.getElementById('notrun');
        const r = line.getBoundingClientRect();
        return {line: line.textContent, bottom: r.bottom, missing: document.querySelectorAll('.missing').length,
                nav: [...document.querySelectorAll('nav a')].map(a => a.textContent),
                ids: [...document.querySelectorAll('section')].map(s => s.id),
                body: document.body.innerText};""")
    assert state["missing"] == 0                               # no yellow "not run" box anywhere
    assert state["bottom"] <= HEIGHT                           # the line is on the first screen too
    for c in collapsed:
        assert c["title"] in state["line"] and c["run"] in state["line"], (c, state["line"])
        assert c["id"] not in state["ids"] and c["title"] not in state["nav"]
        assert state["body"].count(c["title"]) == 1, c["title"]   # named once: in the line
    # The interactive page: no chart section for what was not run, one line naming them.
    browser.get((bench_only["out"] / interactive.FILE).resolve().as_uri())
    page = browser.execute_script("""
        return {nav: [...document.querySelectorAll('nav a')].map(a => a.getAttribute('href')),
                line: (document.getElementById('notrun') || {}).textContent || '',
                ids: [...document.querySelectorAll('section')].map(s => s.id)};""")
    for sid in ("scaling", "streams"):
        assert f"#{sid}" not in page["nav"] and sid not in page["ids"]
    assert "Scaling with database size (make scaling)" in page["line"]
    assert "(make streams)" in page["line"]


def test_qps_figures_load_in_the_page(browser, built):
    browser.get((built["out"] / "index.html").resolve().as_uri())
    imgs = browser.execute_script("""
        return [...document.querySelectorAll('#qps img')].map(i => ({src: i.getAttribute('src'),
                w: i.naturalWidth}));""")
    assert len(imgs) == 4 and all(i["w"] > 800 for i in imgs), imgs
    assert {i["src"] for i in imgs} == {f["file"] for f in built["figures"].values() if f["kind"] == "qps"}
