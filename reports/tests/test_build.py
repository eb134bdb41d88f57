"""The report built from the committed fixture: every figure exists and is drawn from the expected series
(figures.json), missing inputs are named, a baseline gives ratios. Expected numbers come from the values
written out in fixtures/make_fixture.py."""

import json
import shutil

import pytest
from PIL import Image

from reports.build import build_report

APPROX = pytest.approx


def test_every_figure_file_exists_and_is_an_image(built):
    figs = built["figures"]
    assert len(figs) == 21      # 17, and a QPS-vs-recall figure per (dataset, query set)
    for f in figs.values():
        path = built["out"] / f["file"]
        assert path.is_file(), f["file"]
        with Image.open(path) as im:
            assert im.size[0] > 200 and im.size[1] > 100
    html = (built["out"] / "index.html").read_text()
    md = (built["out"] / "report.md").read_text()
    for f in figs.values():
        assert f'src="{f["file"]}"' in html and f"]({f['file']})" in md


def test_accuracy_figures_one_per_dataset_and_query_set(built):
    ids = sorted(i for i in built["figures"] if i.startswith("accuracy:"))
    assert ids == ["accuracy:bandai:heldout:k10", "accuracy:bandai:perturbed:k10",
                   "accuracy:cmu:heldout:k10", "accuracy:cmu:perturbed:k10"]


def test_accuracy_series_cmu_heldout(built):
    s = built["figures"]["accuracy:cmu:heldout:k10"]["series"]
    # every method and peer, the failed flann_autotuned run absent
    assert sorted(s) == ["bbd", "brute", "decoupled", "faiss-hnsw", "flann-randkd", "hnswlib", "kdtree",
                         "lsh", "nanoflann", "paired"]
    assert s["hnswlib"]["peer"] is True and s["kdtree"]["peer"] is False
    lsh = s["lsh"]
    assert lsh["latency_us"] == [30.0, 60.0, 90.0, 140.0] and lsh["recall_at_k"] == [0.62, 0.85, 0.84, 0.95]
    # probes=8 (90 µs, 0.84) is dominated by probes=4 (60 µs, 0.85): not on the frontier
    assert lsh["frontier_recall"] == [[30.0, 0.62], [60.0, 0.85], [140.0, 0.95]]
    assert lsh["frontier_dist_ratio"] == [[30.0, 1.09], [60.0, 1.03], [140.0, 1.01]]
    assert s["kdtree"]["frontier_recall"] == [[50.0, 0.91], [90.0, 0.97], [180.0, 1.0]]
    assert s["hnswlib"]["frontier_recall"] == [[15.0, 0.9], [35.0, 0.99], [110.0, 1.0]]
    assert s["paired"]["settings"] == ["paired(groups=auto:2,sub=kdtree)", "paired(groups=auto:4,sub=kdtree)",
                                       "paired(groups=auto:8,sub=kdtree)"]


def test_perturbed_series_differ_from_heldout(built):
    h = built["figures"]["accuracy:cmu:heldout:k10"]["series"]["lsh"]["latency_us"]
    p = built["figures"]["accuracy:cmu:perturbed:k10"]["series"]["lsh"]["latency_us"]
    assert p == APPROX([0.9 * x for x in h])     # fixture: perturbed latency = 0.9 × heldout


def test_tradeoff_series(built):
    f = built["figures"]["tradeoff:cmu:heldout"]
    s = f["series"]
    assert f["reference"] == "kdtree(leaf=8; eps=0)"
    assert s["labels"] == ["kdtree(leaf=8; eps=0)", "decoupled(sub=kdtree; kj=32)", "paired(groups=auto:2,sub=kdtree)",
                           "paired(groups=auto:4,sub=kdtree)", "paired(groups=auto:8,sub=kdtree)"]
    assert s["group_size"] == [None, 1.0, 2.0, 4.0, 8.0]
    # speed-up = 180 µs / latency
    assert s["speedup"] == APPROX([1.0, 180 / 25, 180 / 35, 180 / 60, 180 / 110])
    assert s["exact_nn_rate"] == [1.0, 0.38, 0.55, 0.71, 0.88]
    assert s["recall_at_1"] == [1.0, 0.41, 0.57, 0.73, 0.89]
    # bandai has paired groups but no decoupled run
    assert built["figures"]["tradeoff:bandai:heldout"]["series"]["labels"][1:] == [
        "paired(groups=auto:2,sub=kdtree)", "paired(groups=auto:4,sub=kdtree)", "paired(groups=auto:8,sub=kdtree)"]


def test_scaling_series_and_exponents(built):
    s = built["figures"]["scaling:cmu:heldout"]["series"]
    lat = s["latency_us_mean"]
    assert sorted(lat) == ["brute", "hnswlib(M=16; ef=50)", "kdtree(leaf=8; eps=0)"]
    assert lat["brute"]["n"] == [10000.0, 30000.0, 100000.0]
    assert lat["brute"]["y"] == APPROX([200.0, 600.0, 2000.0])
    assert lat["brute"]["exponent"] == APPROX(1.0)
    assert lat["kdtree(leaf=8; eps=0)"]["exponent"] == APPROX(0.5)
    assert lat["hnswlib(M=16; ef=50)"]["exponent"] == APPROX(0.2)
    # build time and memory are per built index (method + build params), linear in n in the fixture
    assert sorted(s["build_s"]) == ["brute", "hnswlib(M=16)", "kdtree(leaf=8)"]
    assert s["index_bytes"]["kdtree(leaf=8)"]["y"] == [2e6, 6e6, 2e7]
    assert s["index_bytes"]["kdtree(leaf=8)"]["exponent"] == APPROX(1.0)


def test_transition_series(built):
    s = built["figures"]["transitions:vs-latency"]["series"]
    assert s["success_rate"]["methods"] == ["brute", "kdtree", "lsh(tables=16,bits=12,probes=4)", "decoupled"]
    assert s["success_rate"]["value"] == [1.0, 1.0, 0.9, 0.8]
    assert s["settle_residual_cm_mean"]["value"][0] == APPROX(2.18)   # mean of brute's ten residuals
    d = built["figures"]["transitions:distributions"]["series"]
    assert list(d["settle_residual_cm"]) == ["decoupled", "lsh(tables=16,bits=12,probes=4)", "kdtree", "brute"]
    assert d["settle_residual_cm"]["brute"] == [2.1, 1.8, 3.0, 2.5, 1.2, 2.2, 2.9, 1.7, 2.0, 2.4]
    assert len(d["foot_skate_cm"]["decoupled"]) == 10


def test_filmstrip_and_gif(built):
    fs = built["figures"]["filmstrip:s003"]["series"]["rows"]
    assert [r["method"] for r in fs] == ["brute", "lsh(tables=16,bits=12,probes=4)"]
    assert [r["exact"] for r in fs] == [True, False]
    assert fs[0]["phases"] == ["mocap", "impact", "ragdoll", "settle", "blend", "mocap"]
    # middle frame of each phase: starts 0,20,24,50,62,80 and 90 frames in all
    assert fs[0]["frames"] == [9, 21, 36, 55, 70, 84]
    gif = built["figures"]["animation:s003"]
    assert gif["series"]["stride"] == 1 and len(gif["series"]["frames"]) == 90
    with Image.open(built["out"] / gif["file"]) as im:
        assert im.format == "GIF" and im.n_frames == 90


def test_tables_in_report(built):
    md = (built["out"] / "report.md").read_text()
    # best setting at recall targets, cmu/heldout: 0.9 -> hnswlib ef=10 (15 µs); exact -> kdtree eps=0 (180 µs)
    row = next(l for l in md.splitlines() if l.startswith("| hnswlib |") and "15 µs" in l)
    assert "hnswlib(M=16; ef=10)" in row and "35 µs, r=0.99, hnswlib(M=16; ef=50)" in row
    assert "not reached (best 0.95)" in next(l for l in md.splitlines() if l.startswith("| lsh |"))
    assert "180 µs, r=1, kdtree(leaf=8; eps=0)" in md
    # environment, dataset checksums, the failed run with its error
    assert "Fixture CPU 2.0GHz" in md and "libraries.faiss | 1.9.0-1" in md and "c" * 64 in md
    assert "time budget of 120 s exceeded while autotuning" in md
    assert "not run" not in md


def test_missing_inputs_are_named(fixture_copy, tmp_path):
    shutil.rmtree(fixture_copy / "transitions")
    (fixture_copy / "runs" / "scaling__cmu.json").unlink()
    for f in (fixture_copy / "runs").glob("*paired*"):
        f.unlink()
    (fixture_copy / "runs" / "cmu__decoupled_sub-kdtree.json").unlink()
    (fixture_copy / "runs" / "stream-bandai__kdtree_leaf-16.json").unlink()
    shutil.rmtree(fixture_copy / "pushes")
    out = tmp_path / "out"
    result = build_report(str(fixture_copy), str(out), log=lambda *a: None)
    text = " | ".join(result["not_run"])
    assert "transitions (no " in text and "transition traces (no *.json" in text
    assert "scaling (no search records with scale_of)" in text
    assert "trade-off: no decoupled or paired runs" in text
    assert "streams (no ok stream records; `make streams`)" in text
    html = (out / "index.html").read_text()
    # The sections with nothing to show are gone, named in one line with what runs each (its notes on hover).
    line = next(l for l in html.splitlines() if 'class="notrun"' in l)
    for title, run in (("Transition quality vs search latency", "make bench"), ("Pictures of transitions", "make bench"),
                       ("Scaling with database size", "make scaling"), ("Streams", "make streams"),
                       ("Pushes: what balance and stepping hold", "make pushes")):
        assert title in line and run in line, (title, line)
        assert f"<h2>{title}" not in html
    for needle in ("not run: transitions", "not run: transition traces", "not run: scaling", "not run: pushes"):
        assert needle in line
    assert "The seed&#x27;s trade-off" in line     # its section held only its note (HTML-escaped)
    assert 'class="missing"' not in html       # no yellow box is left anywhere
    ids = [f["id"] for f in json.loads((out / "figures.json").read_text())["figures"]]
    # What is left: the accuracy and QPS figures and the saved-index one (the fixture's loaded faiss-hnsw run).
    assert sorted(i.split(":")[0] for i in ids) == ["accuracy"] * 4 + ["qps"] * 4 + ["saved"]


def test_empty_results_folder_still_builds(tmp_path):
    (tmp_path / "empty").mkdir()
    result = build_report(str(tmp_path / "empty"), str(tmp_path / "out"), log=lambda *a: None)
    assert result["figures"] == []
    assert any(n.startswith("search runs (no folder") for n in result["not_run"])
    assert "not run: search runs" in (tmp_path / "out" / "index.html").read_text()


def test_baseline_comparison(fixture_copy, tmp_path):
    # A "current" run where cmu kdtree got 2x faster and lsh 2x slower than the fixture (the baseline).
    shutil.rmtree(fixture_copy / "transitions")       # not needed here; keeps the test quick
    for name, factor in (("cmu__kdtree_leaf-8.json", 0.5), ("cmu__lsh_tables-16_bits-12.json", 2.0)):
        p = fixture_copy / "runs" / name
        doc = json.loads(p.read_text())
        for r in doc["records"]:
            r["latency_us_mean"] *= factor
        p.write_text(json.dumps(doc))
    from reports.tests.conftest import FIXTURE
    out = tmp_path / "out"
    build_report(str(fixture_copy), str(out), baseline_dir=FIXTURE, log=lambda *a: None)
    md = (out / "report.md").read_text()
    assert "Against the baseline" in md
    lines = md.splitlines()
    kd = next(l for l in lines if l.startswith("| cmu | heldout | kdtree(leaf=8; eps=0) |"))
    assert "| 180 | 90 | 2.00× | faster | 2.00× |" in kd      # brute unchanged: vs-brute ratio equal
    lsh = next(l for l in lines if l.startswith("| cmu | heldout | lsh(bits=12,tables=16; probes=4) |"))
    assert "| 60 | 120 | 0.50× | slower | 0.50× |" in lsh
    per_method = lines[lines.index("### Per method against the baseline"):]
    # 15 kdtree settings (cmu 6, bandai 6, scaling 3), 6 of them 2x faster: geo-mean 2^(6/15) = 1.32
    assert next(l for l in per_method if l.startswith("| kdtree |")) == "| kdtree | 15 | 1.32× | 1.00× | 2.00× | 6 | 0 | 1.32× |"
    assert next(l for l in per_method if l.startswith("| brute |")).endswith("| 0 | 0 | 1.00× |")


def test_records_without_k_or_latency_do_not_break_the_build(fixture_copy, tmp_path):
    shutil.rmtree(fixture_copy / "transitions")       # not needed here; keeps the test quick
    p = fixture_copy / "runs" / "cmu__brute.json"
    doc = json.loads(p.read_text())
    for r in doc["records"]:
        del r["k"]
        r["latency_us_mean"] = None
    p.write_text(json.dumps(doc))
    result = build_report(str(fixture_copy), str(tmp_path / "out"), log=lambda *a: None)
    figs = json.loads((tmp_path / "out" / "figures.json").read_text())["figures"]   # strict JSON parses
    assert any(f["id"] == "accuracy:cmu:heldout:k?" for f in figs)
    assert len(result["figures"]) == 20    # the 12 figures of the fixture (stream, saved-index and push ones included), 4 QPS
    #                                        ones, and brute's k-less group on 2 sets, each with its accuracy and QPS figure
    assert (tmp_path / "out" / "accuracy_cmu_heldout_k-.png").is_file()


def test_unreadable_transitions_and_traces_are_named(fixture_copy, tmp_path):
    (fixture_copy / "transitions" / "summary.json").write_text('{"schema_version": 1, "kind": "transi')
    for f in (fixture_copy / "transitions" / "traces").glob("*.json"):
        f.write_text('{"schema_version": 1, "kind": "transition-trace", "method": "x", "scenario_id": "s",'
                     ' "joints": ["root"], "frames": []}')
    result = build_report(str(fixture_copy), str(tmp_path / "out"), log=lambda *a: None)
    assert "transitions (summary.json unreadable; see skipped input)" in result["not_run"]
    assert "transition traces (every trace file was skipped; see skipped input)" in result["not_run"]
    md = (tmp_path / "out" / "report.md").read_text()
    assert "summary.json: not readable JSON" in md and "brute__s003.json: no frames; skipped" in md


def test_transition_deltas_against_brute(built):
    d = built["figures"]["transitions:deltas"]["series"]
    assert d["settle_residual_cm"]["brute"] == {"mean": 0.0, "ci95_lo": 0.0, "ci95_hi": 0.0}
    assert d["settle_residual_cm"]["kdtree"]["mean"] == 0.0
    # decoupled's residuals minus brute's, scenario by scenario (make_fixture.TRANSITIONS): mean 3.72
    assert d["settle_residual_cm"]["decoupled"]["mean"] == APPROX(3.72)
    lo, hi = d["settle_residual_cm"]["decoupled"]["ci95_lo"], d["settle_residual_cm"]["decoupled"]["ci95_hi"]
    assert 0 < lo < 3.72 < hi
    md = (built["out"] / "report.md").read_text()
    assert "Δ against brute (mean [95% interval] wins/losses/ties)" in md
    assert "transitions:rank-ladder" not in built["figures"]        # no rank methods in the fixture


def test_rank_ladder_and_per_kind_success_from_a_schema_2_summary(tmp_path):
    from reports import fig_transitions, tables

    def entry(r, jump):
        delta = {"blend_jump_cm": {"mean": jump, "ci95_lo": jump - 1, "ci95_hi": jump + 1, "wins": 0, "losses": 5,
                                   "ties": 0}}
        all_ = {"n": 5, "success_rate": 1.0 / r, "search_latency_us_mean": 100.0 * r, "delta_vs_brute": delta}
        return {"exact": r == 1, "kinds": {"all": all_, "fall": {"n": 5, "success_rate": 0.5, "fell_rate": 1.0}}}

    summary = {"methods": {"brute": entry(1, 0.0), "rank(r=10)": entry(10, 8.0), "rank(r=2)": entry(2, 2.0)},
               "scenarios": []}
    ladder = fig_transitions.rank_ladder(summary, str(tmp_path))
    assert ladder["series"]["r"] == [2, 10]
    assert ladder["series"]["blend_jump_cm"]["mean"] == [2.0, 8.0]
    assert ladder["series"]["success_rate"] == [0.5, 0.1]
    assert (tmp_path / ladder["file"]).is_file()
    kinds = tables.transitions_kinds_table(summary)
    assert kinds["headers"][-3:] == ["success brute", "success rank(r=10)", "success rank(r=2)"]
    assert kinds["rows"][0][0] == "fall" and kinds["rows"][0][-1] == "0.5"
    t = tables.transitions_deltas_table(summary)
    row = {r[0]: r for r in t["rows"]}["rank(r=10)"]
    assert row[2] == "+8 [+7, +9] 0/5/0"          # blend_jump_cm column
    assert row[1] == "—"                           # no residual delta given
    assert t["headers"][-1] == "failed (points)" and row[-1] == "—"
    summary["methods"]["rank(r=2)"]["kinds"]["all"]["delta_vs_brute"]["failed"] = {
        "mean": 0.025, "ci95_lo": -0.01, "ci95_hi": 0.06, "wins": 3, "losses": 8, "ties": 189}
    row = {r[0]: r for r in tables.transitions_deltas_table(summary)["rows"]}["rank(r=2)"]
    assert row[-1] == "+2.5 [-1, +6] 3/8/189"      # failure-rate gap in percentage points


def test_transitions_kinds_table_reads_the_per_kind_summaries():
    from reports import tables
    summary = {"methods": [
        {"method": "brute", "by_kind": {"stand-push": {"n": 4, "fell_rate": 0.25, "rest_detected_rate": 1.0,
                                                       "success_rate": 0.5, "assist_peak_n_max": 0.0},
                                        "walk-hit": {"n": 2, "fell_rate": 0.0, "rest_detected_rate": None,
                                                     "success_rate": 1.0, "assist_peak_n_max": 44.1}}},
        {"method": "kdtree", "by_kind": {"stand-push": {"success_rate": 0.25}}}]}
    t = tables.transitions_kinds_table(summary)
    assert t["headers"][0] == "kind" and t["headers"][-2:] == ["success brute", "success kdtree"]
    rows = {r[0]: r for r in t["rows"]}
    assert rows["stand-push"][1:3] == ["4", "0.25"]
    assert rows["stand-push"][-2:] == ["0.5", "0.25"]
    assert rows["walk-hit"][3] == "—"            # nothing fell: no rest rate
    assert rows["walk-hit"][-1] == "—"           # kdtree has no walk-hit entry
    assert tables.transitions_kinds_table({"methods": [{"method": "brute"}]}) is None  # older files


def test_keyframe_sweep_plots_quality_against_tau(tmp_path):
    from reports import fig_transitions

    def doc(tau, rows, succ, jump):
        return {"config": {"keyframe_tau": tau}, "dataset": {"rows_searched": rows},
                "methods": {"brute": {"kinds": {"all": {"success_rate": succ, "blend_jump_cm_mean": jump}}}}}

    assert fig_transitions.keyframe_sweep([doc(0, 100, 0.5, 20.0)], str(tmp_path)) is None   # one τ: nothing
    f = fig_transitions.keyframe_sweep([doc(0.1, 60, 0.4, 22.0), doc(0.0, 100, 0.5, 20.0)], str(tmp_path))
    assert f["series"]["tau"] == [0.0, 0.1] and f["series"]["rows"] == [100, 60]
    assert f["series"]["success_rate"]["brute"] == [0.5, 0.4]
    assert f["series"]["blend_jump_cm_mean"]["brute"] == [20.0, 22.0]
    assert (tmp_path / f["file"]).is_file()


def test_seed_stability_ranks_methods_per_seed_and_pools_distinct_scenarios(tmp_path):
    from reports import fig_transitions, tables

    def doc(seed, rates, failing, docking=False):
        # rates: success rate per method; failing: {method: [scenario ids that failed]} over ids a, b, c, d.
        ms = {m: {"kinds": {"all": {"success_rate": r, "search_latency_us_mean": 1.0 + i,
                                    "delta_vs_brute": {"failed": {"mean": 0.0, "ci95_lo": -0.1, "ci95_hi": 0.1}}}}}
              for i, (m, r) in enumerate(rates.items())}
        sc = [{"method": m, "scenario_id": f"s{n:03d}_{k}", "success": k not in failing.get(m, [])}
              for m in rates for n, k in enumerate("abcd")]
        return {"config": {"seed": seed, "docking": docking, "scenarios": 4}, "methods": ms, "scenarios": sc}

    d1 = doc(1, {"brute": 0.75, "kdtree": 0.75, "lsh": 0.5}, {"brute": ["a"], "kdtree": ["a"], "lsh": ["a", "b"]})
    d2 = doc(2, {"brute": 0.75, "kdtree": 0.75, "lsh": 0.75}, {"brute": ["a"], "kdtree": ["a"], "lsh": ["a"]})
    d3 = doc(3, {"brute": 1.0, "kdtree": 1.0, "lsh": 0.75}, {"lsh": ["c"]})
    d3["methods"]["lsh"]["kinds"]["all"]["delta_vs_brute"]["failed"] = {"mean": 0.25, "ci95_lo": 0.05, "ci95_hi": 0.5}
    assert fig_transitions.seed_stability_stats([d1, d2]) is None           # two seeds: nothing
    assert fig_transitions.seed_stability_stats([d1, d2, doc(3, {"brute": 1.0}, {}, docking=True)]) is None
    st = fig_transitions.seed_stability_stats([d3, d1, d2])
    assert st["seeds"] == [1, 2, 3]
    lsh = st["per_method"]["lsh"]
    assert lsh["ranks"] == [2, 1, 2] and lsh["modal_rank"] == 2 and lsh["modal_rank_seeds"] == 2
    assert st["per_method"]["brute"]["ranks"] == [1, 1, 1]
    assert lsh["tiers"] == ["tied", "tied", "worse"] and lsh["modal_tier_seeds"] == 2
    # Pooled over the distinct scenarios a, b, c, d, each once (ids without the draw number; a real run's
    # repeat has the same outcome, here the last seed's counts): lsh failed c, brute none -> +0.25.
    assert st["pooled_scenarios"] == 4
    mean, lo, hi = lsh["pooled_failed_gap"]
    assert mean == 0.25 and 0.0 <= lo <= mean <= hi <= 1.0 and hi > lo
    assert st["per_method"]["kdtree"]["pooled_failed_gap"] == (0.0, 0.0, 0.0)
    f = fig_transitions.seed_stability([d1, d2, d3], str(tmp_path))
    assert (tmp_path / f["file"]).is_file() and f["series"]["seeds"] == [1, 2, 3]
    t = tables.transitions_seeds_table(f["stats"])
    rows = {r[0]: r for r in t["rows"]}
    assert rows["lsh"][2] == "2 in 2/3" and rows["lsh"][3] == "tied in 2/3" and rows["lsh"][4].startswith("+25.00")
