"""Transitions by database (reports/fig_transitions.database_comparison and tables.transitions_databases_table)
on hand-made summaries: runs that differ only in their database and velocity re-rank are grouped, smallest
database first; measured latencies do not split a group; the table gives each success's change against the
first column and the fallen bodies' median nearest-frame distance from brute's records."""
from reports import fig_transitions, tables


def _doc(name, rows, succ, lat, fallen, rerank=None, seed=1011, delay=1):
    cfg = {"seed": seed, "scenarios": 4, "latency_us": {"brute": lat["brute"]}, "delay_frames": {"brute": delay}}
    if rerank is not None:
        cfg["rerank_velocity"] = rerank
    scen = [{"method": "brute", "fell": True, "handoff_exact_dist": d} for d in fallen]
    scen += [{"method": "brute", "fell": False, "handoff_exact_dist": 0.01},
             {"method": "kdtree", "fell": True, "handoff_exact_dist": 99.0}]  # not brute's: not counted
    return {"config": cfg, "dataset": {"name": name, "rows_searched": rows},
            "methods": {m: {"kinds": {"all": {"success_rate": succ[m], "search_latency_us_mean": lat[m]}}}
                        for m in succ},
            "scenarios": scen}


def test_one_database_alone_is_no_comparison(tmp_path):
    one = _doc("deepmimic", 11432, {"brute": 0.46}, {"brute": 100.0}, [1.0])
    assert fig_transitions.database_groups([one]) is None
    assert fig_transitions.database_comparison([one], str(tmp_path)) is None


def test_databases_are_grouped_smallest_first_with_the_rerank_after_its_plain_run(tmp_path):
    big = _doc("ragdoll-all", 403053, {"brute": 0.315, "kdtree": 0.445}, {"brute": 6490.0, "kdtree": 54.0},
               [1.2, 0.9, 1.0], delay=6)
    small = _doc("deepmimic", 11432, {"brute": 0.46, "kdtree": 0.46}, {"brute": 114.0, "kdtree": 9.9}, [1.1, 0.9])
    reranked = _doc("ragdoll-all", 403053, {"brute": 0.30, "kdtree": 0.47}, {"brute": 6500.0, "kdtree": 55.0},
                    [1.0], rerank=0.1)
    other_seed = _doc("ragdoll-bandai", 300000, {"brute": 0.2}, {"brute": 5000.0}, [1.0], seed=7)
    groups = fig_transitions.database_groups([big, other_seed, reranked, small])
    assert [g["label"] for g in groups] == ["deepmimic", "ragdoll-all", "ragdoll-all, re-rank W=0.1 s"]
    f = fig_transitions.database_comparison([big, other_seed, reranked, small], str(tmp_path))
    assert (tmp_path / f["file"]).is_file()
    assert f["series"]["success_rate"]["ragdoll-all"] == [44.5, 31.5]  # kdtree first: the faster on deepmimic
    assert f["series"]["lying_nearest_median"] == [1.0, 1.0, 1.0]
    t = tables.transitions_databases_table(f)
    rows = {r[0]: r[1:] for r in t["rows"]}
    assert rows["brute"] == ["46.0%, 114 µs", "31.5% (-14.5), 6,490 µs", "30.0% (-16.0), 6,500 µs"]
    assert rows["kdtree"][1] == "44.5% (-1.5), 54 µs"
    assert rows["fallen hand-off → nearest frame, median"] == ["1.000 (n=2)", "1.000 (n=3)", "1.000 (n=1)"]


def test_sentences_name_brute_cost_and_the_paired_rerank_change():
    def scen(method, wins):
        return [{"method": method, "scenario_id": f"s{i}", "success": i < wins, "fell": False,
                 "handoff_exact_dist": 0.1} for i in range(4)]
    small = _doc("deepmimic", 11432, {"brute": 0.5, "kdtree": 0.5}, {"brute": 114.0, "kdtree": 9.9}, [1.0])
    big = _doc("ragdoll-all", 403053, {"brute": 0.25, "kdtree": 0.5}, {"brute": 5429.0, "kdtree": 42.0}, [1.0], delay=5)
    rr = _doc("ragdoll-all", 403053, {"brute": 0.25, "kdtree": 0.75}, {"brute": 5528.0, "kdtree": 93.0}, [1.0], rerank=0.2,
              delay=5)
    big["scenarios"] = scen("kdtree", 2) + scen("brute", 1)
    rr["scenarios"] = scen("kdtree", 3) + scen("brute", 1)
    text = fig_transitions.database_sentences(fig_transitions.database_groups([small, big, rr]))
    assert text[0] == ("On ragdoll-all (403,053 rows), against deepmimic: kdtree 50.0% (+0.0, 42 µs). Exact brute force "
                       "takes 5.4 ms a search there, answers 5 frames late, and succeeds in 25.0% (-25.0 points): the "
                       "search's speed now changes the transitions.")
    assert text[1] == ("Re-ranking the 16 nearest frames by root velocity (W = 0.2 s) on ragdoll-all: kdtree +25.0 points "
                       "(1 won, 0 lost); brute +0.0 points (0 won, 0 lost), paired per scenario.")
