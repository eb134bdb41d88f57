"""interactive.html built from the committed fixture: its chart specs carry the fixture's numbers, the hover
text of a point names its setting and every measured figure, the page is self-contained (plotly.js inlined,
no external URL), and absent inputs are named. The browser half is test_interactive_browser.py."""

import json
import re
from html.parser import HTMLParser

import pytest

from reports import interactive
from reports.build import build_report

APPROX = pytest.approx


def chart_specs(html_text):
    """{chart id: spec} from the page's <script type="application/json" class="chart-spec"> blocks."""
    blocks = re.findall(r'<script type="application/json" class="chart-spec">(.*?)</script>', html_text, re.S)
    specs = [json.loads(b) for b in blocks]
    return {s["id"]: s for s in specs}


class _Refs(HTMLParser):
    """Every URL-valued attribute of every tag (script text is data, not tags, and is not looked into)."""

    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("src", "href", "action", "data", "poster", "srcset", "formaction") or \
                    (tag == "link" and name == "href") or (tag == "meta" and name == "content" and "url=" in
                                                             (value or "").lower()):
                self.refs.append((tag, name, value or ""))


def external_refs(html_text):
    """Attributes that would load or link something outside the folder: a scheme (http:, file:, data: ...)
    or a protocol-relative //host. Relative names and #fragments are fine; <link> and <script src> are
    never fine (the page inlines what it needs)."""
    p = _Refs()
    p.feed(html_text)
    bad = []
    for tag, name, value in p.refs:
        v = value.strip()
        if (tag in ("link", "script") or re.match(r"^([a-z][a-z0-9+.-]*:|//)", v, re.I)) and not v.startswith("#"):
            bad.append(f"<{tag} {name}={v!r}>")
    return bad


@pytest.fixture(scope="module")
def page(built):
    text = (built["out"] / interactive.FILE).read_text()
    return {"text": text, "specs": chart_specs(text)}


def test_page_is_self_contained(page):
    text = page["text"]
    assert external_refs(text) == []
    # plotly.js itself is inlined: the pinned package's bundle, whole
    js = interactive.plotly_js()
    assert len(js) > 1_000_000 and js in text


def test_external_reference_checker_catches_loads():
    """The check above can fail: every way a page could pull something in is flagged."""
    for snippet in ('<script src="https://cdn.example/plotly.js"></script>', '<img src="//cdn.example/a.png">',
                    '<link rel="stylesheet" href="style.css">', '<a href="http://example.org/">x</a>',
                    '<iframe src="file:///etc/passwd"></iframe>', '<img srcset="https://e.example/a.png 2x">'):
        assert external_refs(f"<html><body>{snippet}</body></html>") != [], snippet
    assert external_refs('<a href="index.html">r</a><a href="#accuracy">a</a><img src="x.png">') == []


def test_index_and_markdown_link_the_page(built):
    assert f'<a href="{interactive.FILE}">' in (built["out"] / "index.html").read_text()
    assert f"]({interactive.FILE})" in (built["out"] / "report.md").read_text()
    assert built["result"]["interactive"]["file"] == interactive.FILE


def test_one_accuracy_chart_per_static_figure(page, built):
    acc = sorted(i for i in page["specs"] if i.startswith("accuracy-"))
    assert acc == ["accuracy-bandai_heldout_k10", "accuracy-bandai_perturbed_k10", "accuracy-cmu_heldout_k10",
                   "accuracy-cmu_perturbed_k10"]
    # the same methods as the static figure, ours listed before peers
    spec = page["specs"]["accuracy-cmu_heldout_k10"]
    names = [s["name"] for s in spec["series"]]
    static = built["figures"]["accuracy:cmu:heldout:k10"]["series"]
    assert sorted(names) == sorted(static)
    peers = [s["peer"] for s in spec["series"]]
    assert peers == sorted(peers)           # False (ours) first
    assert {s["name"] for s in spec["series"] if s["peer"]} == {"faiss-hnsw", "flann-randkd", "hnswlib", "nanoflann"}
    # every number drawn matches the static figure's series
    for s in spec["series"]:
        d = s["data"]["all"]
        assert d["latency_us_mean"] == APPROX(static[s["name"]]["latency_us"])
        assert d["recall_at_k"] == APPROX(static[s["name"]]["recall_at_k"])
        assert d["mean_dist_ratio"] == APPROX(static[s["name"]]["mean_dist_ratio"])
        assert len(d["text"]) == len(d["qps"]) == len(d["latency_us_p99"])
    assert [o["field"] for o in spec["x"]] == ["latency_us_mean", "latency_us_p50", "latency_us_p99", "qps"]
    assert [o["field"] for o in spec["y"]] == ["recall_at_k", "mean_dist_ratio", "recall_at_1"]


def test_hover_text_of_one_point(page):
    """fixtures/results/runs/cmu__hnswlib_M-16.json, first record: hnswlib(M=16,ef=10)."""
    s = next(s for s in page["specs"]["accuracy-cmu_heldout_k10"]["series"] if s["name"] == "hnswlib")
    d = s["data"]["all"]
    i = next(i for i, t in enumerate(d["text"]) if "hnswlib(M=16,ef=10)" in t)
    assert (d["latency_us_mean"][i], d["latency_us_p50"][i], d["latency_us_p99"][i]) == (15.0, 14.25, 31.5)
    assert d["qps"][i] == APPROX(66666.667) and d["recall_at_k"][i] == 0.9
    t = d["text"][i]
    for part in ("<b>hnswlib(M=16,ef=10)</b>", "method: <b>hnswlib (peer)</b>", "build params: <b>M=16</b>",
                 "query params: <b>ef=10</b>", "recall@10: <b>0.9</b>", "recall@1: <b>0.92</b>",
                 "distance ratio mean / max: <b>1.015 / 1.045</b>",
                 "latency mean / p50 / p99: <b>15 / 14.25 / 31.5 µs</b>", "QPS (1 thread): <b>6.667e+04</b>",
                 "memory: <b>22.89 MiB</b>",        # 24,000,000 bytes / 2^20
                 "build time: <b>0.24 s</b>", "distance evaluations / query: <b>300</b>"):
        assert part in t, (part, t)


def test_looks_tell_twenty_methods_apart():
    keys = [f"ours{i}" for i in range(8)] + [f"peer{i}" for i in range(12)]
    looks = interactive.Looks(keys)
    pairs = {(looks.color(k), looks.symbol(k)) for k in keys}
    assert len(pairs) == 20
    # a peer that shares a colour with one of ours never shares its shape too (and draws open/dashed anyway)
    assert len({looks.color(k) for k in keys}) == len(interactive.PALETTE) == 12
    assert looks.color("ours0") == looks.color("peer4") and looks.symbol("ours0") != looks.symbol("peer4")


def test_transition_chart(page, fixture_dir):
    spec = page["specs"]["transitions-scores"]
    with open(f"{fixture_dir}/transitions/summary.json") as f:
        summary = json.load(f)
    assert [s["key"] for s in spec["subsets"]] == ["all", "fall", "walk-hit"]
    assert sorted(s["name"] for s in spec["series"]) == sorted(summary["methods"])
    brute = next(s for s in spec["series"] if s["name"] == "brute")
    for kind in ("all", "fall", "walk-hit"):
        want = summary["methods"]["brute"]["kinds"][kind]
        got = brute["data"][kind]
        assert got["search_latency_us_mean"] == [want["search_latency_us_mean"]]
        assert got["success_rate"] == [want["success_rate"]]
        assert got["settle_residual_cm_mean"] == [want["settle_residual_cm_mean"]]
        assert f"scenarios: <b>{want['n']}</b>" in got["text"][0]
    assert brute["data"]["all"]["success_rate"] == [1.0] and brute["data"]["all"]["fell_rate"] == [0.5]
    assert {o["field"] for o in spec["y"]} >= {"success_rate", "blend_jump_cm_mean", "foot_skate_cm_mean"}


def test_stream_chart(page):
    spec = page["specs"]["streams-bandai_k10"]
    s = next(s for s in spec["series"] if s["name"] == "kdtree(leaf=16) / cross-style-exhausted")
    d = s["data"]["all"]
    assert d["rate_hz"] == [30.0, 60.0, 120.0]
    assert d["speedup_vs_cold"] == APPROX([1.0, 1.1, 1.4]) and d["warm_fraction"] == APPROX([0.3, 0.4, 0.55])
    assert "query set: <b>cross-style-exhausted@60hz</b>" in d["text"][1]
    assert "answers identical to cold: <b>yes</b>" in d["text"][1]
    assert s["dash"] == "dash" and spec["connect"] == "sorted"   # the first source after held-out clips
    by_source = {}
    for x in spec["series"]:
        by_source.setdefault(x["name"].rsplit(" / ", 1)[1], set()).add(x["dash"])
    assert all(len(d) == 1 for d in by_source.values())          # one dash per source, whatever the method
    assert len({d for ds in by_source.values() for d in ds}) == len(by_source)  # and no two sources alike
    assert by_source.get("heldout", {"solid"}) == {"solid"}


def test_absent_inputs_are_named(fixture_copy, tmp_path):
    import shutil
    shutil.rmtree(fixture_copy / "transitions")
    for p in (fixture_copy / "runs").glob("stream-*"):
        p.unlink()
    out = tmp_path / "out"
    build_report(str(fixture_copy), str(out), log=lambda *a: None)
    text = (out / interactive.FILE).read_text()
    # The sections without charts are named in one line (with what runs each), not listed or drawn.
    line = next(l for l in text.splitlines() if 'id="notrun"' in l)
    assert "Transition scores vs search latency (make bench)" in line
    assert "Streams: warm-started exact search against frame rate (make streams)" in line
    assert 'href="#transitions"' not in text and 'href="#streams"' not in text
    ids = chart_specs(text)
    assert "transitions-scores" not in ids and len([i for i in ids if i.startswith("accuracy-")]) == 4


def test_script_end_in_data_cannot_break_the_page():
    """A spec string holding '</script>' stays inside its JSON block."""
    spec = {"id": "c", "title": "t", "caption": "c", "connect": "none", "subsets": [{"key": "all", "label": "all"}],
            "x": [{"field": "a", "label": "a", "better": "low", "log": False}],
            "y": [{"field": "b", "label": "b", "better": "low", "log": False}],
            "series": [{"name": "</script><script>alert(1)</script>", "peer": False, "color": "#000000",
                        "symbol": "circle", "data": {"all": {"a": [1.0], "b": [2.0], "text": ["x"]}}}]}
    text = interactive.render_page([{"id": "s", "title": "S", "charts": [spec]}], "gen", plotly_source="")
    assert chart_specs(text)["c"]["series"][0]["name"] == "</script><script>alert(1)</script>"
    assert "<script>alert(1)" not in text


def test_scenario_chart(page, fixture_dir):
    """A point per scenario record; fixture scenario s000 of brute: walk-hit, latency 2300 µs, residual 2.1 cm."""
    spec = page["specs"]["transitions-scenarios"]
    with open(f"{fixture_dir}/transitions/summary.json") as f:
        scen = json.load(f)["scenarios"]
    assert sum(len(s["data"]["all"]["text"]) for s in spec["series"]) == len(scen) == 40
    brute = next(s for s in spec["series"] if s["name"] == "brute")
    walk = brute["data"]["walk-hit"]
    assert len(walk["text"]) == 5 and len(brute["data"]["fall"]["text"]) == 5
    i = next(i for i, t in enumerate(walk["text"]) if "s000" in t)
    assert walk["latency_us"][i] == 2300.0 and walk["settle_residual_cm"][i] == 2.1
    for part in ("kind: <b>walk-hit</b>", "clip: <b>walk</b>", "impact: <b>chest, 150 N·s at 0°</b>",
                 "outcome: <b>success</b>", "matched: <b>getup frame 100 (distance 0.3, ratio to exact 1)</b>"):
        assert part in walk["text"][i], (part, walk["text"][i])
    failed = [t for s in spec["series"] for t in s["data"]["all"]["text"] if "outcome: <b>failed" in t]
    want = [sc for sc in scen if sc.get("success") is False]
    assert len(failed) == len(want)
    assert want and sum("failure: <b>" in t for t in failed) == sum(bool(sc.get("failure_reason")) for sc in want)


def test_scaling_chart(page):
    """fixtures/results/runs/scaling__cmu.json: brute at n = 10k, 30k, 100k with mean latency 200, 600, 2000 µs."""
    spec = page["specs"]["scaling-cmu_heldout_k10"]
    assert [s["name"] for s in spec["series"]] == ["brute", "kdtree(leaf=8; eps=0)", "hnswlib(M=16; ef=50)"]
    d = spec["series"][0]["data"]["all"]
    assert d["n_base"] == [10000.0, 30000.0, 100000.0] and d["latency_us_mean"] == [200.0, 600.0, 2000.0]
    assert "database size n: <b>10,000</b>" in d["text"][0]
    assert spec["series"][2]["peer"] is True and spec["connect"] == "sorted"


def test_without_plotly_the_page_is_named_not_run(monkeypatch, tmp_path, fixture_dir):
    """An old virtualenv without plotly still gets the static report, which says why the page is absent."""
    import builtins
    real_import = builtins.__import__

    def no_plotly(name, *a, **kw):
        if name == "plotly" or name.startswith("plotly."):
            raise ImportError("No module named 'plotly'")
        return real_import(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_plotly)
    out = tmp_path / "out"
    result = build_report(fixture_dir, str(out), log=lambda *a: None)
    assert result["interactive"] is None and not (out / interactive.FILE).exists()
    note = next(n for n in result["not_run"] if n.startswith("interactive page"))
    assert "No module named 'plotly'" in note and "install-deps" in note
    assert f'href="{interactive.FILE}"' not in (out / "index.html").read_text()
