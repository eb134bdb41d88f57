"""The report's saved-index section (docs/harness.md, "Index cache"): load time against build time per
built index, from hand-written results folders. A build time comes from a built run in the results, else
from a loaded record's cached_build_s; each run counts once however many sweep points it has; a method
only ever built, or loaded without a known build time, has no row; without any loaded record the section
says it was not run."""

import json

from reports import metrics
from reports.build import build_report


def rec(method, source, build_s=None, load_s=None, cached=None, dataset="bandai", ef=None, params=None,
        file_bytes=None):
    r = {"dataset": dataset, "query_set": "heldout", "method": method,
         "library": "hnswlib" if method == "hnswlib" else "posebench", "build_params": params or {},
         "query_params": {"ef": ef} if ef else {}, "k": 10, "status": "ok", "recall_at_k": 0.9,
         "recall_at_1": 0.9, "latency_us_mean": 20.0, "n_base": 50000, "n_query": 100, "exact": False,
         "index_source": source, "build_s": build_s}
    if source == "loaded":
        r["load_s"] = load_s
        r["cached_build_s"] = cached
    if file_bytes is not None:
        r["index_file_bytes"] = file_bytes
    return r


def write_run(root, name, records):
    (root / "runs").mkdir(parents=True, exist_ok=True)
    (root / "posebench-results.json").write_text(json.dumps({"schema_version": 1, "kind": "results-folder"}))
    doc = {"schema_version": 1, "kind": "search-run", "complete": True, "status": "ok", "records": records,
           "dataset": {"name": "bandai"}, "environment": {}}
    (root / "runs" / f"{name}.json").write_text(json.dumps(doc))


def test_load_vs_build_pairs_build_and_load_per_index():
    hn = {"M": "16", "ef_construction": "100"}
    records = [
        # hnswlib: built in one run (two sweep points, one build), loaded in two others.
        dict(rec("hnswlib", "built", build_s=10.0, ef=16, params=hn, file_bytes=2 ** 21), _file="a"),
        dict(rec("hnswlib", "built", build_s=10.0, ef=64, params=hn), _file="a"),
        dict(rec("hnswlib", "loaded", load_s=0.2, cached=12.0, ef=16, params=hn), _file="b"),
        dict(rec("hnswlib", "loaded", load_s=0.4, cached=12.0, ef=64, params=hn), _file="c"),
        # kdtree: only loaded; its build time is the cache entry's.
        dict(rec("kdtree", "loaded", load_s=0.05, cached=0.5), _file="d"),
        # bbd: loaded, no build time known anywhere -> no row. lsh: only built -> no row.
        dict(rec("bbd", "loaded", load_s=0.05), _file="e"),
        dict(rec("lsh", "built", build_s=1.0), _file="f"),
    ]
    rows = metrics.load_vs_build(records)
    assert [(r["label"], r["build_from"]) for r in rows] == [
        ("hnswlib(M=16,ef_construction=100)", "built"), ("kdtree", "cache entry")]
    h, k = rows
    assert h["build_s"] == 10.0                     # the built run, counted once for its two points
    assert abs(h["load_s"] - 0.3) < 1e-12           # median of the two loaded runs
    assert abs(h["speedup"] - 10.0 / 0.3) < 1e-9
    assert h["file_bytes"] == 2 ** 21
    assert k["build_s"] == 0.5 and k["load_s"] == 0.05 and abs(k["speedup"] - 10.0) < 1e-9


def test_saved_section_figure_and_table(tmp_path):
    hn = {"M": "16", "ef_construction": "100"}
    write_run(tmp_path / "first", "bandai__hnswlib", [rec("hnswlib", "built", build_s=8.0, ef=16, params=hn)])
    write_run(tmp_path / "second", "bandai__hnswlib", [
        rec("hnswlib", "loaded", load_s=0.25, cached=8.0, ef=16, params=hn, file_bytes=3 * 2 ** 20)])
    out = tmp_path / "out"
    result = build_report([str(tmp_path / "first"), str(tmp_path / "second")], str(out), log=lambda *a: None)
    figs = {f["id"]: f for f in json.loads((out / "figures.json").read_text())["figures"]}
    f = figs["saved:bandai"]
    assert (out / f["file"]).is_file()
    assert f["series"]["labels"] == ["hnswlib(M=16,ef_construction=100)"]
    assert f["series"]["build_s"] == [8.0] and f["series"]["load_s"] == [0.25]
    assert f["series"]["speedup"] == [32.0]
    sec = next(s for s in result["doc"]["sections"] if s["id"] == "saved")
    table = next(b for b in sec["blocks"] if b["type"] == "table")
    assert table["rows"] == [["bandai", "hnswlib(M=16,ef_construction=100)", "50000", "8", "built", "0.25", "32",
                              "3"]]
    assert "Saved indexes" in (out / "report.md").read_text()
    assert not any(n.startswith("saved indexes") for n in result["not_run"])


def test_no_loaded_records_says_not_run(tmp_path):
    write_run(tmp_path / "res", "bandai__kdtree", [rec("kdtree", "built", build_s=0.5)])
    result = build_report(str(tmp_path / "res"), str(tmp_path / "out"), log=lambda *a: None)
    assert any(n.startswith("saved indexes (no record loaded") for n in result["not_run"])
    # The section has nothing to show: it is not drawn, and the one not-run line names it.
    assert all(s["id"] != "saved" for s in result["doc"]["sections"])
    saved = next(c for c in result["collapsed"] if c["id"] == "saved")
    assert saved["run"] == "posebench run --index-cache DIR, twice"
    assert saved["notes"][0].startswith("not run: saved indexes (no record loaded")


def test_full_fixture_has_its_loaded_peer_in_the_section(built):
    # The fixture's cmu faiss-hnsw run was loaded from an index cache (build_s null, cached_build_s 0.24).
    f = built["figures"]["saved:cmu"]
    assert f["series"]["labels"] == ["faiss-hnsw(M=16)"]
    assert f["series"]["build_s"] == [0.24] and f["series"]["load_s"] == [0.012]
    assert f["series"]["build_from"] == ["cache entry"]
    md = (built["out"] / "report.md").read_text()
    assert "| cmu | faiss-hnsw(M=16) |" in md
