"""interactive.html in a real browser: Debian's chromium, driven through Debian's chromium-driver by selenium.

The page must load from file:// with no console message and no resource fetched, a mouse over a point must
show its hover label, a legend click must hide its series, and the axis controls must redraw the Pareto
frontier the static figures draw. Screenshots go to the pytest tmp dir and build/report-tests/.

Skipped only when chromium or chromedriver is not installed (.ci/install-deps.sh installs both, so CI runs
it); selenium itself is pinned in reports/requirements.txt and a missing selenium is an error, not a skip.
Network is cut off inside the browser (every host name resolves to nothing), so a page that tried to fetch
anything would log an error here instead of silently working online.
"""

import base64
import json
import os
import shutil

import pytest
from selenium import webdriver
from selenium.common.exceptions import TimeoutException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import Select, WebDriverWait

from reports import interactive

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ARTIFACTS = os.path.join(REPO, "build", "report-tests")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")

pytestmark = pytest.mark.skipif(CHROMIUM is None or DRIVER is None,
                                reason="chromium or chromedriver missing (apt-get install chromium chromium-driver)")


def make_driver(tmp):
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-extensions", "--disable-default-apps",
              # tall enough for the whole fixture page: nothing scrolls, so a hover label survives a screenshot
              "--window-size=1400,5600",
              f"--user-data-dir={tmp / 'chromium-profile'}", f"--disk-cache-dir={tmp / 'chromium-cache'}",
              # no name resolves: any fetch from outside fails (and logs) instead of reaching a network
              "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # An explicit driver path: selenium never runs its Selenium Manager (which would try to download one).
    service = Service(executable_path=DRIVER, log_output=str(tmp / "chromedriver.log"))
    return webdriver.Chrome(service=service, options=opts)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("chromium")
    d = make_driver(tmp)
    d.set_page_load_timeout(120)
    d.set_script_timeout(60)
    try:
        yield d
    finally:
        d.quit()


def open_page(driver, path):
    driver.get(path.resolve().as_uri())
    n = driver.execute_script("return document.querySelectorAll('script.chart-spec').length")
    try:
        WebDriverWait(driver, 60).until(
            lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-charts-ready") in (str(n), "error"))
    except TimeoutException:
        pytest.fail(f"charts not drawn within 60 s; console: {driver.get_log('browser')}")
    assert driver.find_element(By.TAG_NAME, "body").get_attribute("data-charts-ready") == str(n)
    return n


def console(driver):
    return [e for e in driver.get_log("browser")]


def gd_js(chart_id):
    return f"document.getElementById({json.dumps(chart_id)}).querySelector('.plot')"


def trace_index(driver, chart_id, name):
    return driver.execute_script(f"return {gd_js(chart_id)}.data.findIndex(t => t.name === arguments[0])", name)


def save_bytes(tmp_path, name, png):
    """A screenshot kept as a test artifact: in the pytest tmp dir and in build/report-tests/."""
    shot = tmp_path / name
    shot.write_bytes(png)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10000
    os.makedirs(ARTIFACTS, exist_ok=True)
    shutil.copy(shot, os.path.join(ARTIFACTS, name))
    print(f"screenshot: {shot} (copy in {ARTIFACTS})")


@pytest.fixture(scope="module")
def loaded(browser, built):
    page = built["out"] / interactive.FILE
    n = open_page(browser, page)
    return {"driver": browser, "n": n, "log": console(browser), "page": page}


def test_page_loads_without_console_messages_or_fetches(loaded):
    d = loaded["driver"]
    assert loaded["n"] == 8   # 4 accuracy, scaling, transition scores and scenarios, streams (test_interactive.py)
    assert loaded["log"] == [], loaded["log"]
    fetched = d.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert [u for u in fetched if not u.startswith(("data:", "blob:"))] == []
    # every chart drew its series
    for cid, n_series in (("accuracy-cmu_heldout_k10", 10), ("scaling-cmu_heldout_k10", 3), ("transitions-scores", 4),
                          ("transitions-scenarios", 4), ("streams-bandai_k10", 2)):
        assert d.execute_script(f"return {gd_js(cid)}.querySelectorAll('.scatterlayer .trace').length") == n_series


def test_hover_shows_the_points_numbers(loaded, tmp_path):
    d = loaded["driver"]
    cid = "accuracy-cmu_heldout_k10"
    i = trace_index(d, cid, "hnswlib")
    assert i >= 0
    # the first drawn point of the trace (its fastest frontier point), hovered by a real mouse move
    pt = d.execute_script(f"return {gd_js(cid)}.querySelectorAll('.scatterlayer .trace')[arguments[0]]"
                          ".querySelector('.points path')", i)
    ActionChains(d).move_to_element(pt).perform()
    WebDriverWait(d, 10).until(lambda d: d.find_elements(By.CSS_SELECTOR, f"#{cid} .hoverlayer .hovertext"))
    label = d.find_element(By.CSS_SELECTOR, f"#{cid} .hoverlayer .hovertext").text
    for part in ("hnswlib(M=16,ef=", "query params: ef=", "recall@10:", "distance ratio mean / max:",
                 "latency mean / p50 / p99:", "QPS (1 thread):", "memory:", "MiB", "build time:"):
        assert part in label, (part, label)
    # the chart with its label, wherever the mouse move scrolled the window (page coordinates)
    r = d.execute_script(f"var b=document.getElementById({json.dumps(cid)}).getBoundingClientRect();"
                         "return [b.left+window.scrollX, b.top+window.scrollY, b.width, b.height]")
    shot = d.execute_cdp_cmd("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": False, "clip": {
        "x": r[0], "y": r[1], "width": r[2], "height": r[3], "scale": 1}})
    save_bytes(tmp_path, "interactive-hover.png", base64.b64decode(shot["data"]))
    # off the plot (onto its controls, just above it, in view): the label goes away
    ActionChains(d).move_to_element(d.find_element(By.CSS_SELECTOR, f"#{cid} .controls")).perform()
    WebDriverWait(d, 10).until(lambda d: not d.find_elements(By.CSS_SELECTOR, f"#{cid} .hoverlayer .hovertext"))


def test_legend_click_hides_and_shows_a_series(loaded):
    d = loaded["driver"]
    cid = "accuracy-cmu_heldout_k10"
    i = trace_index(d, cid, "kdtree")
    drawn = f"return {gd_js(cid)}.querySelectorAll('.scatterlayer .trace').length"
    n0 = d.execute_script(drawn)
    item = next(e for e in d.find_elements(By.CSS_SELECTOR, f"#{cid} .legend .traces")
                if e.find_element(By.CSS_SELECTOR, ".legendtext").text == "kdtree")
    d.execute_script("arguments[0].scrollIntoView({block:'center'})", item)
    item.find_element(By.CSS_SELECTOR, ".legendtoggle").click()
    WebDriverWait(d, 10).until(lambda d: d.execute_script(f"return {gd_js(cid)}.data[arguments[0]].visible", i)
                               == "legendonly")
    assert d.execute_script(drawn) == n0 - 1
    # only that series: every other trace still drawn
    vis = d.execute_script(f"return {gd_js(cid)}.data.map(t => t.visible)")
    assert [v for j, v in enumerate(vis) if j != i and v == "legendonly"] == []
    # hidden series stay hidden when the axes change
    Select(d.find_element(By.CSS_SELECTOR, f"#{cid} select.ctl-y")).select_by_value("mean_dist_ratio")
    WebDriverWait(d, 10).until(lambda d: d.execute_script(
        f"return {gd_js(cid)}.layout.yaxis.title.text").startswith("mean distance ratio"))
    assert d.execute_script(f"return {gd_js(cid)}.data[arguments[0]].visible", i) == "legendonly"
    item = next(e for e in d.find_elements(By.CSS_SELECTOR, f"#{cid} .legend .traces")
                if e.find_element(By.CSS_SELECTOR, ".legendtext").text == "kdtree")
    item.find_element(By.CSS_SELECTOR, ".legendtoggle").click()
    WebDriverWait(d, 10).until(lambda d: d.execute_script(f"return {gd_js(cid)}.data[arguments[0]].visible", i)
                               is True)
    assert d.execute_script(drawn) == n0


def frontier_drawn(d, cid, i):
    """The joined part of a drawn trace: its points before the first gap (null)."""
    xs, ys = d.execute_script(f"var t={gd_js(cid)}.data[arguments[0]]; return [t.x, t.y]", i)
    n = xs.index(None) if None in xs else len(xs)
    return [v for x, y in zip(xs[:n], ys[:n]) for v in (x, y)]


def test_axis_controls_redraw_the_frontier(loaded, built):
    """The page's own frontier (JavaScript) equals the static figures' (metrics.pareto_frontier) for
    recall and distance ratio; QPS and the scale controls switch the axis."""
    d = loaded["driver"]
    cid = "accuracy-cmu_heldout_k10"
    static = built["figures"]["accuracy:cmu:heldout:k10"]["series"]
    sel = lambda name: Select(d.find_element(By.CSS_SELECTOR, f"#{cid} select.ctl-{name}"))  # noqa: E731
    layout = lambda key: d.execute_script(f"return {gd_js(cid)}.layout.{key}")  # noqa: E731
    for y, key in (("recall_at_k", "frontier_recall"), ("mean_dist_ratio", "frontier_dist_ratio")):
        sel("y").select_by_value(y)
        WebDriverWait(d, 10).until(lambda d: d.execute_script(
            f"return {gd_js(cid)}.data[0].y.filter(v => v !== null).length") > 0)
        names = d.execute_script(f"return {gd_js(cid)}.data.map(t => t.name)")
        for i, name in enumerate(names):
            want = [v for p in static[name][key] for v in p]
            assert want and frontier_drawn(d, cid, i) == pytest.approx(want), (y, name)
    assert layout("yaxis.type") == "linear"
    sel("yscale").select_by_value("log")
    WebDriverWait(d, 10).until(lambda d: layout("yaxis.type") == "log")
    sel("x").select_by_value("qps")
    WebDriverWait(d, 10).until(lambda d: layout("xaxis.title.text").startswith("queries per second"))
    assert layout("xaxis.type") == "log"
    spec = next(s for s in json.loads(d.execute_script(
        f"return document.querySelector('#{cid} script.chart-spec').textContent"))["series"])
    i = trace_index(d, cid, spec["name"])
    drawn = d.execute_script(f"return {gd_js(cid)}.data[arguments[0]].x.filter(v => v !== null)", i)
    assert sorted(drawn) == sorted(v for v in spec["data"]["all"]["qps"] if v is not None)
    sel("xscale").select_by_value("linear")
    WebDriverWait(d, 10).until(lambda d: layout("xaxis.type") == "linear")


def test_transition_kind_control(loaded, fixture_dir):
    d = loaded["driver"]
    cid = "transitions-scores"
    with open(f"{fixture_dir}/transitions/summary.json") as f:
        summary = json.load(f)
    i = trace_index(d, cid, "brute")
    Select(d.find_element(By.CSS_SELECTOR, f"#{cid} select.ctl-y")).select_by_value("settle_residual_cm_mean")
    Select(d.find_element(By.CSS_SELECTOR, f"#{cid} select.ctl-subset")).select_by_value("walk-hit")
    want = summary["methods"]["brute"]["kinds"]["walk-hit"]
    WebDriverWait(d, 10).until(lambda d: d.execute_script(f"return {gd_js(cid)}.data[arguments[0]].y[0]", i)
                               == pytest.approx(want["settle_residual_cm_mean"]))
    assert d.execute_script(f"return {gd_js(cid)}.data[arguments[0]].x[0]", i) == pytest.approx(
        want["search_latency_us_mean"])


def test_no_new_console_messages_after_interaction(loaded, tmp_path):
    d = loaded["driver"]
    assert console(d) == []
    # the whole page, beyond the window (Chromium's DevTools screenshot)
    shot = d.execute_cdp_cmd("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True})
    save_bytes(tmp_path, "interactive.png", base64.b64decode(shot["data"]))


def test_console_and_fetch_checks_are_real(browser, built, tmp_path):
    """A copy of the page that logs an error and tries to load an image from outside fails both checks."""
    text = (built["out"] / interactive.FILE).read_text()
    bad = text.replace("</body>", '<img src="https://cdn.posebench.invalid/x.png">'
                                  "<script>console.error('planted error')</script></body>")
    page = tmp_path / "bad.html"
    page.write_text(bad)
    open_page(browser, page)
    WebDriverWait(browser, 10).until(lambda d: d.execute_script(
        "return performance.getEntriesByType('resource').length") > 0)
    log = console(browser)
    assert any("planted error" in e["message"] and e["level"] == "SEVERE" for e in log), log
    assert any("cdn.posebench.invalid" in e["message"] for e in log), log
