"""The report's motion-matching section (reports/motion_matching.py), from hand-written result folders: which
datasets are motion matching (the run file's dataset block, else its signature's build options), the
ratios the sentences state against each peer and the verdict on each target, the table's choice per method,
the frontier figure's series, the stream figure's speed-ups by search interval, and a pose-only folder
saying the section was not run."""

import json

from reports.build import build_report
from reports.fig_streams import search_interval, source_kind


def rec(method, latency, recall, query_set="heldout", library="posebench", exact=None, qp=None, dataset="bandai-mm"):
    return {"dataset": dataset, "query_set": query_set, "method": method, "library": library,
            "build_params": {}, "query_params": qp or {}, "k": 10, "status": "ok", "recall_at_k": recall,
            "recall_at_1": recall, "latency_us_mean": latency, "latency_us_p99": 3 * latency, "n_base": 1000,
            "n_query": 100, "exact": exact if exact is not None else recall >= 1.0}


def stream(query_set, speedup, warm, method="kdtree", dataset="bandai-mm", interval=None):
    r = {"kind": "stream", "dataset": dataset, "query_set": query_set, "method": method, "library": "posebench",
         "build_params": {}, "query_params": {}, "k": 10, "status": "ok", "rate_hz": 60, "n_query": 500,
         "n_streams": 4, "latency_us_mean": 60.0 / speedup, "cold_latency_us_mean": 60.0, "speedup_vs_cold": speedup,
         "warm_fraction": warm, "identical_to_cold": True, "step_m_median": 0.1, "kth_dist_m_median": 1.0}
    if interval is not None:
        r["interval"] = interval
    return r


def write_run(root, name, records, dataset, kind_in="dataset"):
    (root / "runs").mkdir(parents=True, exist_ok=True)
    (root / "posebench-results.json").write_text(json.dumps({"schema_version": 1, "kind": "results-folder"}))
    ds = {"name": dataset}
    doc = {"schema_version": 1, "kind": "search-run", "complete": True, "status": "ok", "records": records,
           "run": {"dataset": dataset}, "dataset": ds, "environment": {}}
    if kind_in == "dataset":
        ds["feature_kind"] = "motion-matching"
    elif kind_in == "signature":   # run files from before the dataset block said it
        doc["signature"] = json.dumps({"build": {"rate_hz": 60, "features": "motion-matching"}})
    (root / "runs" / f"{name}.json").write_text(json.dumps(doc))


def test_interval_is_part_of_the_source():
    assert source_kind("heldout@60hz-every5") == "heldout-every5"
    assert source_kind("heldout@60hz") == "heldout"
    assert search_interval({"query_set": "cross-style-x@60hz-every10"}) == 10
    assert search_interval({"query_set": "heldout@60hz", "interval": 5}) == 5
    assert search_interval({"query_set": "heldout@60hz"}) == 1


def test_section_states_the_ratios_and_verdicts(tmp_path):
    res = tmp_path / "res"
    write_run(res, "bandai-mm__all", [
        rec("kdtree", 80.0, 1.0), rec("brute", 900.0, 1.0),
        rec("mm-aabb", 1200.0, 1.0, library="holden-mm"),                       # 15x: meets >= 10x
        rec("ue-pcaknn", 200.0, 0.995, library="unreal-posesearch", qp={"candidates": 100}),  # 2.5x: misses >= 3x
        rec("ue-pcaknn", 100.0, 0.95, library="unreal-posesearch", qp={"candidates": 20}),    # below 0.99: not it
        rec("kdtree", 90.0, 1.0, query_set="perturbed"),
        rec("mm-aabb", 720.0, 1.0, query_set="perturbed", library="holden-mm"),  # 8x: misses
    ], "bandai-mm")
    write_run(res, "stream-bandai-mm__kdtree", [
        stream("heldout@60hz", 2.5, 0.99), stream("heldout@60hz-every5", 1.2, 0.9, interval=5),
        stream("heldout@60hz-every10", 0.9, 0.6)], "bandai-mm", kind_in="signature")
    write_run(res, "bandai__kdtree", [rec("kdtree", 30.0, 1.0, dataset="bandai")], "bandai", kind_in=None)
    out = tmp_path / "out"
    result = build_report(str(res), str(out), log=lambda *a: None)
    assert result["results"].feature_kinds == {"bandai-mm": "motion-matching"}
    sec = next(s for s in result["doc"]["sections"] if s["id"] == "motion-matching")
    text = " ".join(b["text"] for b in sec["blocks"] if b["type"] == "text")
    assert "15.0× faster than Holden's mm-aabb" in text and "meets the ≥ 10× target" in text
    assert "2.5× faster than Unreal's ue-pcaknn" in text and "misses the ≥ 3× target" in text
    assert "8.0× faster than Holden's mm-aabb" in text   # perturbed
    assert "Unreal's ue-pcaknn did not run or never reached recall@k ≥ 0.99" in text  # none on perturbed
    assert "2.50× (misses the ≥ 5× target)" in text and "identical answers" in text
    assert "bandai," not in text                          # the pose dataset stays out
    table = next(b for b in sec["blocks"] if b["type"] == "table" and "where each method stands" in b["title"])
    rows = {(r[0], r[1]): r for r in table["rows"]}
    assert rows[("heldout", "unreal-posesearch/ue-pcaknn (peer)")][3] == "≥ 0.99"
    assert rows[("heldout", "unreal-posesearch/ue-pcaknn (peer)")][7] == "2.5"
    assert rows[("heldout", "holden-mm/mm-aabb (peer)")][7] == "15"
    assert [r[1] for r in table["rows"] if r[0] == "heldout"][0] == "kdtree"   # fastest first
    figs = {f["id"]: f for f in json.loads((out / "figures.json").read_text())["figures"]}
    fr = figs["motion-matching:bandai-mm"]
    assert (out / fr["file"]).is_file()
    assert fr["series"]["heldout/unreal-posesearch/ue-pcaknn"]["frontier"] == [[100.0, 0.95], [200.0, 0.995]]
    st = figs["motion-matching-streams:bandai-mm"]["series"]["kdtree@60"]
    assert st["interval"] == [1, 5, 10] and st["speedup_vs_cold"] == [2.5, 1.2, 0.9]
    assert "motion-matching:bandai" not in figs


def test_pose_only_results_say_not_run(tmp_path):
    write_run(tmp_path / "res", "bandai__kdtree", [rec("kdtree", 30.0, 1.0, dataset="bandai")], "bandai", kind_in=None)
    result = build_report(str(tmp_path / "res"), str(tmp_path / "out"), log=lambda *a: None)
    assert any(n.startswith("motion matching (no motion-matching dataset") for n in result["not_run"])
    assert not any(f["id"].startswith("motion-matching") for f in result["figures"])
