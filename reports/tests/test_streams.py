"""The report's stream section (docs/streams.md): built from a hand-written results folder whose run file
holds stream records (kind "stream") beside one search record. The figure's series must be the records'
speed-ups and warm fractions by rate, the table must list every ok record, stream records must stay out of
the search figures, a failed stream record must be listed with the failures, and a folder without stream
records must say the section was not run."""

import json

from reports.build import build_report
from reports.fig_streams import source_kind


def stream_record(source, rate, speedup, warm, method="kdtree", status="ok", identical=True):
    rec = {"kind": "stream", "dataset": "bandai", "query_set": source, "method": method, "library": "posebench",
           "build_params": {}, "query_params": {}, "k": 10, "status": status, "rate_hz": rate,
           "n_query": 1000, "n_streams": 10, "latency_us_mean": 30.0 / speedup if speedup else None, "cold_latency_us_mean": 30.0,
           "speedup_vs_cold": speedup, "warm_fraction": warm, "identical_to_cold": identical,
           "step_m_median": 0.05, "kth_dist_m_median": 0.06}
    if status != "ok":
        rec["error"] = "stream heldout@30hz failed: boom"
    return rec


def search_record():
    return {"dataset": "bandai", "query_set": "heldout", "method": "kdtree", "library": "posebench",
            "build_params": {}, "query_params": {}, "k": 10, "status": "ok", "recall_at_k": 1.0,
            "recall_at_1": 1.0, "latency_us_mean": 30.0, "n_base": 1000, "n_query": 100, "exact": True}


def write_results(root, records):
    (root / "runs").mkdir(parents=True)
    (root / "posebench-results.json").write_text(json.dumps({"schema_version": 1, "kind": "results-folder"}))
    doc = {"schema_version": 1, "kind": "search-run", "complete": True, "status": "ok", "records": records,
           "dataset": {"name": "bandai"}, "environment": {}}
    (root / "runs" / "stream-bandai__kdtree.json").write_text(json.dumps(doc))


def test_source_kind_drops_the_rate():
    assert source_kind("cross-style-exhausted@60hz") == "cross-style-exhausted"
    assert source_kind("heldout@120hz") == "heldout"
    assert source_kind("folder:ragdoll") == "folder:ragdoll"


def test_stream_section_figure_and_table(tmp_path):
    recs = [stream_record("heldout@30hz", 30, 1.1, 0.05), stream_record("heldout@120hz", 120, 1.6, 0.4),
            stream_record("heldout@60hz", 60, 1.3, 0.2),
            stream_record("cross-style-exhausted@30hz", 30, 0.9, 0.3),
            stream_record("folder:ragdoll", None, 2.0, 0.7),
            stream_record("heldout@30hz", 30, 0.0, 0.0, method="bbd", status="failed"),
            search_record()]
    write_results(tmp_path / "res", recs)
    out = tmp_path / "out"
    result = build_report(str(tmp_path / "res"), str(out), log=lambda *a: None)
    assert len(result["results"].streams) == 6 and len(result["results"].records) == 1
    figs = {f["id"]: f for f in json.loads((out / "figures.json").read_text())["figures"]}
    f = figs["streams:bandai:k10"]
    assert (out / f["file"]).is_file()
    held = f["series"]["kdtree / heldout"]
    assert held["rate_hz"] == [30.0, 60.0, 120.0]          # sorted by rate, not record order
    assert held["speedup_vs_cold"] == [1.1, 1.3, 1.6]
    assert held["warm_fraction"] == [0.05, 0.2, 0.4]
    assert held["identical_to_cold"] == [True, True, True]
    assert f["series"]["kdtree / cross-style-exhausted"]["speedup_vs_cold"] == [0.9]
    assert not any("ragdoll" in name for name in f["series"])  # no rate: table only
    assert not any("bbd" in name for name in f["series"])      # failed: not drawn
    # Stream records do not leak into the search figures (they have no recall).
    acc = figs["accuracy:bandai:heldout:k10"]["series"]
    assert sorted(acc) == ["kdtree"]
    sec = next(s for s in result["doc"]["sections"] if s["id"] == "streams")
    table = next(b for b in sec["blocks"] if b["type"] == "table")
    assert len(table["rows"]) == 5
    assert [r[2] for r in table["rows"]].count("folder:ragdoll") == 1
    row = next(r for r in table["rows"] if r[2] == "heldout" and r[3] == "120")
    assert row[8] == "1.6" and row[9] == "0.4" and row[10] == "yes"
    fails = next(s for s in result["doc"]["sections"] if s["id"] == "failures")
    assert "boom" in json.dumps(fails)
    assert "streams" in (out / "report.md").read_text().lower()


def test_no_stream_records_says_not_run(tmp_path):
    write_results(tmp_path / "res", [search_record()])
    result = build_report(str(tmp_path / "res"), str(tmp_path / "out"), log=lambda *a: None)
    assert "streams (no ok stream records; `make streams`)" in result["not_run"]
    assert not any(f["id"].startswith("streams:") for f in result["figures"])


def test_fixture_stream_section(built):
    # fixtures/make_fixture.py streams(): heldout speed-ups 1.1/1.2/1.3 at 30/60/120 Hz, warm 0.05/0.2/0.35.
    s = built["figures"]["streams:bandai:k10"]["series"]
    assert sorted(s) == ["kdtree(leaf=16) / cross-style-exhausted", "kdtree(leaf=16) / heldout"]
    held = s["kdtree(leaf=16) / heldout"]
    assert held["rate_hz"] == [30.0, 60.0, 120.0]
    assert held["speedup_vs_cold"] == [1.1, 1.2, 1.3] and held["warm_fraction"] == [0.05, 0.2, 0.35]
    md = (built["out"] / "report.md").read_text()
    assert "Streams: warm-started exact search against frame rate" in md
