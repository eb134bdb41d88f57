"""The answer-first table (reports/answer.py), the collapsed not-run line, and the QPS-vs-recall figure,
on hand-made records and the committed fixture (issue 34)."""

import glob
import json
import math
import shutil

import pytest

from reports import answer
from reports.build import build_report
from reports.fig_qps import qps_frontier


def rec(method, p50, recall, exact=False, library="posebench", **extra):
    r = {"dataset": "d", "query_set": "q", "method": method, "library": library, "k": 10, "threads": 2,
         "build_params": {}, "query_params": {}, "recall_at_k": recall, "latency_us_p50": p50,
         "latency_us_mean": p50 * 1.1, "latency_us_p99": p50 * 3, "qps": 1e6 / p50, "qps_all_threads": 1.8e6 / p50,
         "build_s": 0.5, "index_bytes": 2_000_000, "exact": exact, "status": "ok"}
    r.update(extra)
    return r


RECORDS = [
    rec("ivf", 10.0, 0.95, query_params={"nprobe": "16"}),
    rec("hnswlib", 8.0, 0.92, library="hnswlib", query_params={"ef": "16"}),
    rec("hnswlib", 30.0, 0.97, library="hnswlib", query_params={"ef": "64"}),
    rec("lsh", 20.0, 1.0),                   # recall 1 on these queries, but never exact by its trait
    rec("kdtree", 50.0, 1.0, exact=True, build_params={"leaf": "64", "pcs": "16"}, config_spec="kdtree"),
    rec("brute", 100.0, 1.0, exact=True),
    rec("vptree", 5.0, 0.5),                 # fastest of all but reaches no target
]


def by_target(rows):
    return {r["target"]: r for r in rows}


def test_fastest_by_p50_per_target_with_runner_up_ratio():
    rows = by_target(answer.answer_rows(RECORDS, 10))
    w = rows[0.9]
    assert answer.full_spec(w["winner"]) == "hnswlib(ef=16)"
    assert answer.full_spec(w["runner_up"]) == "ivf(nprobe=16)" and w["ratio"] == pytest.approx(10 / 8)
    assert w["cells"][2] == "★ hnswlib" and w["cells"][9] == "ivf ×1.25"
    assert w["cells"][8] == "ef=16"     # the query parameter that got there (no config_spec: build params)
    assert w["cells"][3:8] == ["8", "24", "225,000 (2 thr)", "500 ms", "2 MB"]
    # 0.99: lsh's recall of 1 counts (it is a recall target), hnswlib's 0.97 does not
    w = rows[0.99]
    assert answer.full_spec(w["winner"]) == "lsh" and answer.full_spec(w["runner_up"]) == "kdtree(leaf=64,pcs=16)"
    assert w["ratio"] == pytest.approx(2.5)
    # exact: the registry trait decides, so lsh at recall 1 is not a candidate
    w = rows["exact"]
    assert answer.full_spec(w["winner"]) == "kdtree(leaf=64,pcs=16)" and answer.full_spec(w["runner_up"]) == "brute"
    assert w["cells"][8] == "defaults"  # asked for as bare "kdtree": its defaults, full spec on hover
    assert w["ratio"] == pytest.approx(2.0)
    # hover: the full spec and its recall
    assert w["titles"][2].startswith("kdtree(leaf=64,pcs=16) — recall@10 1")


def test_exact_falls_back_to_recall_one_only_without_the_trait():
    old = [{k: v for k, v in r.items() if k != "exact"} for r in RECORDS]
    w = by_target(answer.answer_rows(old, 10))["exact"]
    assert answer.full_spec(w["winner"]) == "lsh"


def test_a_target_nobody_reaches_says_so():
    rows = by_target(answer.answer_rows([rec("vptree", 5.0, 0.5), rec("lsh", 6.0, 0.8)], 10))
    assert rows[0.9]["winner"] is None and rows[0.9]["cells"][2] == "none reached (best recall 0.8)"
    assert rows["exact"]["winner"] is None


def test_a_cached_build_is_marked_with_the_recorded_build_time():
    recs = [rec("hnswlib", 8.0, 0.95, library="hnswlib", index_source="loaded", build_s=0.0, cached_build_s=12.5,
                load_s=0.1), rec("ivf", 10.0, 0.95)]
    row = by_target(answer.answer_rows(recs, 10))[0.9]
    assert row["cached"] and row["cells"][6] == "12.5 s †"
    t = answer.answer_tables(recs)[0]
    assert any(f.startswith("† loaded from the index cache") for f in t["footnotes"])
    assert "[1] hnswlib" in t["footnotes"][0]
    assert t["rows"][0][2] == "★ hnswlib [1]"


SUMMARY_ANSWER = {
    "tolerance_eps": {"eps": 0.2, "gap_points": 0.6, "ci95_lo_points": -0.4, "ci95_hi_points": 1.7,
                      "bound_points": 2, "scenarios": 1000},
    "characters": {"frame_budget_us": 1000, "bound_points": 2, "scenarios": 1000,
                   "methods": {"brute": {"characters": 16, "ci95_hi_points": 1.9},
                               "kdtree": {"characters": 64, "ci95_hi_points": 1.8},
                               "lsh": {"characters": None}}}}


def test_transitions_sentences_from_a_hand_made_summary():
    s = answer.transitions_sentences({"answer": SUMMARY_ANSWER})
    assert s == [
        "Answers within (1+0.2) of the nearest frame transition as well as exact search: the largest E whose failure "
        "gap to brute stays within 2 points at 95% (failure gap to brute +0.6 points, 95% interval [-0.4, +1.7] over "
        "1,000 scenarios).",
        "Within a 1 ms frame budget, kdtree keeps up with 64 characters; brute with 16; lsh with none (the most "
        "characters whose failure gap to brute stays within 2 points at 95%)."]
    none = answer.transitions_sentences({"answer": {"tolerance_eps": {"eps": None, "bound_points": 2}}})
    assert none == ["No tolerance E tried keeps the failure gap to brute within 2 points at 95%."]
    for bad in (None, {}, {"answer": 3}, {"answer": {"tolerance_eps": "x", "characters": {"methods": []}}}):
        assert answer.transitions_sentences(bad) == []


def test_the_report_leads_with_the_answer_and_the_sentences(fixture_copy, tmp_path):
    p = fixture_copy / "transitions" / "summary.json"
    summary = json.loads(p.read_text())
    summary["answer"] = SUMMARY_ANSWER
    p.write_text(json.dumps(summary))
    result = build_report(str(fixture_copy), str(tmp_path / "out"), log=lambda *a: None)
    html = (tmp_path / "out" / "index.html").read_text()
    # The answer section comes before the table of contents, the sentences in it and atop transitions.
    assert html.index('id="answer"') < html.index("<nav>")
    sentence = "kdtree keeps up with 64 characters"
    assert html.count(sentence) == 2 and html.index(sentence) < html.index("<nav>")
    assert html.index('id="transitions"') < html.rindex(sentence)
    # cmu heldout (fixture): 0.9 -> hnswlib ef=10 (p50 14.25) vs faiss-hnsw ef_search=16 (19); exact ->
    # nanoflann eps=0 (142.5) vs kdtree eps=0 (171); hnswlib ef=200 has recall 1 but is not exact.
    cmu = next(t for t in result["answer"]["tables"] if t["dataset"] == "cmu")
    rows = {(r["query_set"], r["target"]): r for r in cmu["rows"]}
    assert rows[("heldout", 0.9)]["winner"] == "hnswlib(M=16; ef=10)"
    assert rows[("heldout", 0.9)]["ratio"] == pytest.approx(19.0 / 14.25)
    assert rows[("heldout", "exact")]["winner"] == "nanoflann(leaf=10; eps=0)"
    assert rows[("heldout", "exact")]["runner_up"] == "kdtree(leaf=8; eps=0)"
    assert 'title="hnswlib(M=16; ef=10) — recall@10 0.9"' in html
    md = (tmp_path / "out" / "report.md").read_text()
    assert md.index("## Which method") < md.index("## Summary")


def test_sections_not_run_collapse_into_one_line(fixture_copy, tmp_path):
    """What `make bench` alone leaves empty: scaling, streams, motion matching, saved indexes and pushes."""
    (fixture_copy / "runs" / "scaling__cmu.json").unlink()
    (fixture_copy / "runs" / "stream-bandai__kdtree_leaf-16.json").unlink()
    shutil.rmtree(fixture_copy / "pushes")
    p = fixture_copy / "runs" / "cmu__faiss-hnsw_M-16.json"
    doc = json.loads(p.read_text())
    for r in doc["records"]:
        r.pop("index_source", None)
    p.write_text(json.dumps(doc))
    result = build_report(str(fixture_copy), str(tmp_path / "out"), log=lambda *a: None)
    assert [(c["id"], c["run"]) for c in result["collapsed"]] == [
        ("scaling", "make scaling"), ("streams", "make streams"), ("motion-matching", "make motion-matching"),
        ("saved", "posebench run --index-cache DIR, twice"), ("pushes", "make pushes")]
    html = (tmp_path / "out" / "index.html").read_text()
    lines = [l for l in html.splitlines() if 'class="notrun"' in l]
    assert len(lines) == 1 and html.index(lines[0]) < html.index("<nav>")
    for c in result["collapsed"]:
        assert f'id="{c["id"]}"' not in html and f'href="#{c["id"]}"' not in html
        assert html.count(c["title"]) == 1          # named once: in the line
    assert 'class="missing"' not in html


def test_qps_figure_draws_the_frontier_and_a_tick_at_each_decade(built, fixture_dir):
    f = built["figures"]["qps:cmu:heldout:k10"]
    recs = [r for p in glob.glob(fixture_dir + "/runs/cmu__*.json")
            for r in json.load(open(p))["records"]
            if r["query_set"] == "heldout" and r.get("status") == "ok"]
    want = qps_frontier((r["recall_at_k"], r["qps"]) for r in recs)
    for panel in ("all", "zoom"):
        drawn = f["drawn"][panel]
        assert [x for p in drawn["frontier"] for x in p] == pytest.approx([x for p in want for x in p])
        lo, hi = drawn["ylim"]
        decades = range(round(math.log10(lo)), round(math.log10(hi)) + 1)
        labelled = {round(math.log10(v), 9) for v, _ in drawn["y_ticks"]}
        assert all(float(d) in labelled for d in decades), (decades, drawn["y_ticks"])
        assert len(drawn["y_ticks"]) >= 2
    # the frontier is monotone: more recall costs QPS
    assert all(a[0] < b[0] and a[1] > b[1] for a, b in zip(want, want[1:]))
    assert f["legend_overlaps_axes"] is False
    # run counts: a run is a run file (one built index), not a sweep point
    n_files = len({p for p in glob.glob(fixture_dir + "/runs/cmu__*.json")
                   if any(r["query_set"] == "heldout" and r.get("status") == "ok"
                          for r in json.load(open(p))["records"])})
    assert f["runs"] == n_files == 12 and f["settings"] == len(recs) == 22
    assert f"{n_files} runs, {len(recs)} settings." in f["caption"]
    assert f"{n_files} runs, {len(recs)} settings." in built["figures"]["accuracy:cmu:heldout:k10"]["caption"]


def test_qps_frontier_on_hand_made_points():
    pts = [(0.5, 1000), (0.9, 800), (0.8, 500), (1.0, 100), (1.0, 50), (0.95, 900), (None, 5), (0.7, 0)]
    assert qps_frontier(pts) == [(0.5, 1000.0), (0.95, 900.0), (1.0, 100.0)]


def test_records_with_a_cost_pass_get_the_roofline_section(fixture_copy, tmp_path):
    """Records from before the cost pass have no cost_* fields and no roofline section; with them, a table."""
    p = fixture_copy / "runs" / "cmu__brute.json"
    doc = json.loads(p.read_text())
    for r in doc["records"]:
        r.update({"cost_queries": 5, "cost_nodes_mean": 10.0, "cost_bounds_mean": 0.0, "cost_dists_mean": 100.0,
                  "cost_index_bytes_mean": 0.0, "cost_base_bytes_mean": 6400.0, "cost_cycles_mean": 5e4,
                  "cost_cycles_source": "rdtsc", "oracle_dists_mean": 12.0, "oracle_nodes_mean": 3.0,
                  "oracle_bounds_mean": 40.0, "oracle_index_bytes_mean": 1024.0, "oracle_base_bytes_mean": 768.0})
    p.write_text(json.dumps(doc))
    build_report(str(fixture_copy), str(tmp_path / "out"), log=lambda *a: None)
    html = (tmp_path / "out" / "index.html").read_text()
    assert 'id="roofline"' in html and "minimum (oracle)" in html and "100 (×8.3)" in html
