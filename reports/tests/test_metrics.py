"""metrics.py on hand-made cases (expected values worked out by hand in the comments)."""

import math

import pytest

from reports import metrics


def test_pareto_frontier_recall_hand_case():
    # (latency, recall). (3, 0.5) is dominated by (2, 0.6); (4, 0.6) only ties 0.6 -> dominated;
    # (1, 0.2) and (1, 0.1) share x: only the better is kept; NaN is ignored.
    pts = [(5, 0.9), (3, 0.5), (2, 0.6), (1, 0.1), (1, 0.2), (4, 0.6), (6, 0.95), (float("nan"), 1.0), (7, 0.7)]
    assert metrics.pareto_frontier(pts, maximize_y=True) == [(1, 0.2), (2, 0.6), (5, 0.9), (6, 0.95)]


def test_pareto_frontier_minimize_hand_case():
    # (latency, distance ratio): smaller is better on both.
    pts = [(10, 1.5), (20, 1.2), (15, 1.6), (30, 1.2), (40, 1.0), (5, 2.0)]
    assert metrics.pareto_frontier(pts, maximize_y=False) == [(5, 2.0), (10, 1.5), (20, 1.2), (40, 1.0)]


def test_pareto_frontier_empty_and_single():
    assert metrics.pareto_frontier([]) == []
    assert metrics.pareto_frontier([(1.0, 0.5)]) == [(1.0, 0.5)]


def test_growth_exponent():
    ns = [1e4, 3e4, 1e5]
    assert metrics.growth_exponent(ns, [2 * n for n in ns]) == pytest.approx(1.0)
    assert metrics.growth_exponent(ns, [5 * n ** 0.5 for n in ns]) == pytest.approx(0.5)
    # y = n log n between 1e4 and 1e5: log-log slope ~ 1.1 (d ln(n ln n)/d ln n = 1 + 1/ln n ~ 1.1)
    assert metrics.growth_exponent(ns, [n * math.log(n) for n in ns]) == pytest.approx(1.1, abs=0.01)
    assert math.isnan(metrics.growth_exponent([1e4, 1e4], [1, 2]))     # one distinct size
    assert math.isnan(metrics.growth_exponent([1e4, 3e4], [0, 1]))     # log of 0 dropped -> one point


def rec(method, lat, recall, **kw):
    return {"method": method, "library": kw.pop("library", "posebench"), "latency_us_mean": lat,
            "recall_at_k": recall, "build_params": kw.pop("build", {}), "query_params": kw.pop("query", {}),
            "dataset": "d", "query_set": "q", "k": 10.0, "threads": 1.0, **kw}


def test_best_at_recall_picks_fastest_meeting_target():
    rs = [rec("kdtree", 100, 1.0, query={"eps": 0}), rec("kdtree", 40, 0.95, query={"eps": 0.5}),
          rec("kdtree", 20, 0.89, query={"eps": 1}), rec("lsh", 10, 0.5), rec("brute", 900, 0.9999999999)]
    b = metrics.best_at_recall(rs, 0.9)
    assert b["kdtree"]["latency_us_mean"] == 40 and b["lsh"] is None
    exact = metrics.best_at_recall(rs, 1.0)
    assert exact["kdtree"]["latency_us_mean"] == 100
    assert exact["brute"]["latency_us_mean"] == 900     # within EXACT_TOL of 1


def test_series_key_prefixes_peer_library_only_when_needed():
    assert metrics.series_key({"method": "hnsw", "library": "faiss"}) == "faiss/hnsw"
    assert metrics.series_key({"method": "flann_kdtree", "library": "flann"}) == "flann_kdtree"
    assert metrics.series_key({"method": "kdtree", "library": "posebench"}) == "kdtree"


def test_compare_to_baseline_ratios():
    cur = [rec("kdtree", 50, 1.0), rec("lsh", 30, 0.9), rec("bbd", 10, 1.0), rec("new", 5, 1.0)]
    base = [rec("kdtree", 100, 1.0), rec("lsh", 30, 0.9), rec("bbd", 5, 1.0), rec("gone", 5, 1.0)]
    rows, only_cur, only_base = metrics.compare_to_baseline(cur, base)
    by = {r["setting"]: r for r in rows}
    assert by["kdtree"]["ratio"] == pytest.approx(2.0) and by["kdtree"]["verdict"] == "faster"
    assert by["lsh"]["ratio"] == pytest.approx(1.0) and by["lsh"]["verdict"] == "same"
    assert by["bbd"]["ratio"] == pytest.approx(0.5) and by["bbd"]["verdict"] == "slower"
    assert [r["setting"] for r in rows] == ["kdtree", "lsh", "bbd"]
    assert (only_cur, only_base) == (1, 1)


def test_ratio_vs_brute_cancels_machine_load():
    # Everything 2x slower now (a busy machine), kdtree additionally unchanged relative to brute.
    cur = [rec("brute", 2000, 1.0), rec("kdtree", 100, 1.0), rec("lsh", 40, 0.9)]
    base = [rec("brute", 1000, 1.0), rec("kdtree", 50, 1.0), rec("lsh", 40, 0.9)]
    rows, _, _ = metrics.compare_to_baseline(cur, base)
    by = {r["setting"]: r for r in rows}
    assert by["kdtree"]["ratio"] == pytest.approx(0.5) and by["kdtree"]["ratio_vs_brute"] == pytest.approx(1.0)
    assert by["lsh"]["ratio"] == pytest.approx(1.0) and by["lsh"]["ratio_vs_brute"] == pytest.approx(2.0)


def test_natural_key_orders_numbers_by_value():
    labels = ["paired(kj=128)", "paired(kj=8)", "paired(kj=32)", "paired(combine=vote,kj=32)"]
    assert sorted(labels, key=metrics.natural_key) == ["paired(combine=vote,kj=32)", "paired(kj=8)",
                                                       "paired(kj=32)", "paired(kj=128)"]


def test_tie_tolerant_recall_mirrors_the_cpp_definition():
    # Same hand cases as tests/test_harness_metrics.cpp (true k-th distance 10: slack 1e-3 + 1e-6).
    assert metrics.tie_tolerant_recall([[10.0005]], [[10.0]], 1) == 1.0
    assert metrics.tie_tolerant_recall([[10.002]], [[10.0]], 1) == 0.0
    assert metrics.tie_tolerant_recall([[1, 2], [1, 3]], [[1, 2], [1, 2]], 2) == 0.75
    # a missing id never counts; slots past the base size are not counted
    assert metrics.tie_tolerant_recall([[1, 1]], [[1, 1]], 2, ids=[[0, -1]]) == 0.5
    assert metrics.tie_tolerant_recall([[1, math.inf]], [[1, math.inf]], 2, ids=[[0, -1]]) == 1.0
    assert metrics.RECALL_REL_TOL == 1e-4 and metrics.RECALL_ABS_TOL == 1e-6


def test_best_setting_table_says_when_a_method_is_no_faster_than_brute():
    from reports import tables

    def rec(method, lat, recall):
        return {"dataset": "bandai", "query_set": "xcontent", "k": 10, "method": method, "library": "posebench",
                "latency_us_mean": lat, "recall_at_k": recall, "build_params": {}, "query_params": {}}

    recs = [rec("brute", 100.0, 1.0), rec("lsh", 40.0, 0.85), rec("lsh", 120.0, 0.95), rec("ivf", 30.0, 0.995)]
    (t,) = tables.best_at_recall_tables(recs)
    rows = {r[0]: r for r in t["rows"]}
    assert rows["lsh"][1].endswith("— no faster than brute")  # 0.9 reached only at 120 µs >= brute's 100
    assert "not reached (best 0.95)" in rows["lsh"][2]
    assert "no faster than brute" not in rows["ivf"][1] and "no faster than brute" not in rows["brute"][3]
    assert "no faster than brute" in t["caption"]


def test_lsh_defaults_table_gives_each_query_set_its_verdict():
    from reports import tables

    def rec(qs, method, lat, recall, cand=0.0, config="lsh", label="default", spec="lsh(w=auto)"):
        return {"dataset": "bandai", "query_set": qs, "k": 10, "method": method, "library": "posebench",
                "latency_us_mean": lat, "recall_at_k": recall, "candidates_mean": cand, "n_base": 1000,
                "config_spec": config, "query_label": label, "spec": spec, "threads": 1,
                "build_params": {}, "query_params": {}}

    recs = [
        rec("easy", "brute", 100.0, 1.0), rec("easy", "lsh", 20.0, 0.95, cand=80),             # met, 5x
        rec("over", "brute", 100.0, 1.0), rec("over", "lsh", 30.0, 0.95, cand=150),            # 15% > 10%
        rec("over", "lsh", 60.0, 0.92, cand=90, label="probes=64", spec="lsh(probes=64)"),     # a tuned one gets there
        rec("hard", "brute", 50.0, 1.0), rec("hard", "lsh", 70.0, 0.6, cand=60),               # nothing gets there
        rec("hard", "lsh", 40.0, 0.8, cand=99, label="probes=4", spec="lsh(probes=4)"),
        rec("nolsh", "brute", 50.0, 1.0),
    ]
    t = tables.lsh_defaults_table(recs)
    rows = {r[0]: r for r in t["rows"]}
    assert set(rows) == {"bandai, easy", "bandai, over", "bandai, hard"}
    assert rows["bandai, easy"][2:4] == ["0.95", "8%"] and rows["bandai, easy"][6] == "met; 5× faster than brute"
    assert rows["bandai, over"][6].startswith("missed at the defaults; lsh(probes=64) reaches r=0.92")
    assert rows["bandai, over"][6].endswith("(1.7× faster than brute)")
    # the best within 10% is 0.8 at 40 us against brute's 50: faster, but below the target
    assert rows["bandai, hard"][6] == ("missed: no measured lsh setting reaches 0.9 within 10% of the base "
                                       "(best r=0.8, 1.2× faster than brute)")
    assert tables.lsh_defaults_table([rec("x", "brute", 1.0, 1.0)]) is None


def test_roofline_table_sets_each_cost_beside_the_oracles_minimum():
    from reports import tables

    def rec(method, lat, dists, nodes, idx, base, oracle=True, cycles=1000.0):
        r = {"dataset": "bandai", "query_set": "xstyle", "k": 10, "method": method, "library": "posebench",
             "latency_us_mean": lat, "build_params": {}, "query_params": {}, "cost_dists_mean": dists,
             "cost_nodes_mean": nodes, "cost_bounds_mean": 2.0 * nodes, "cost_index_bytes_mean": idx,
             "cost_base_bytes_mean": base, "cost_cycles_mean": cycles, "cost_instructions_mean": None,
             "cost_cache_misses_mean": None, "cost_cycles_source": "rdtsc"}
        if oracle:
            r.update({"oracle_dists_mean": 20.0, "oracle_nodes_mean": 50.0, "oracle_bounds_mean": 100.0,
                      "oracle_index_bytes_mean": 1024.0, "oracle_base_bytes_mean": 1024.0})
        return r

    recs = [rec("kdtree", 100.0, 60.0, 200.0, 4096.0, 4096.0),
            rec("kdtree", 100.0, 60.0, 200.0, 4096.0, 4096.0),            # another thread count: one row
            rec("brute", 900.0, 1000.0, 1000.0, 0.0, 64000.0),
            rec("peer", 50.0, 30.0, 0.0, None, None, oracle=False),       # no lines, no oracle: no ratio
            {"dataset": "bandai", "query_set": "xstyle", "k": 10, "method": "old", "latency_us_mean": 1.0}]
    (t,) = tables.roofline_tables(recs)
    rows = {r[0]: r for r in t["rows"]}
    assert set(rows) == {"kdtree", "brute", "peer", "minimum (oracle)"}   # no cost fields: left out
    assert [r[0] for r in t["rows"]][-1] == "minimum (oracle)"
    assert rows["kdtree"][5] == "200 (×4)" and rows["kdtree"][7] == "60 (×3)"
    assert rows["kdtree"][8] == "8 (×4)"                                  # 8 KiB against the minimum's 2
    assert rows["brute"][7] == "1000 (×50)"
    assert rows["peer"][7] == "30" and rows["peer"][8] == "—"
    assert rows["minimum (oracle)"][5:] == ["50", "100", "20", "2"]
    assert "rdtsc" in t["caption"]
    assert tables.roofline_tables([recs[-1]]) == []
