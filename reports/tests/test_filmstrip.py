"""Choosing which traces to draw, and the skeleton's bones."""

import numpy as np
import pytest

from reports import fig_filmstrip, skeleton


def t(method, scenario="s1"):
    return {"method": method, "scenario_id": scenario, "frames": [], "joints": list(skeleton.JOINTS)}


def test_is_exact():
    assert fig_filmstrip.is_exact("brute") and fig_filmstrip.is_exact("kdtree(leaf=8)")
    assert fig_filmstrip.is_exact("kdtree(eps=0)")
    assert not fig_filmstrip.is_exact("kdtree(leaf=8,eps=0.5)")
    assert fig_filmstrip.is_exact("bbd(eps=0)") and not fig_filmstrip.is_exact("bbd(eps=0.2)")
    assert not fig_filmstrip.is_exact("lsh(tables=8)") and not fig_filmstrip.is_exact("decoupled")
    # A trace's own trait wins over the fallback list (any method the registry calls exact).
    assert fig_filmstrip.is_exact({"method": "newtree(leaf=4)", "exact": True})
    assert not fig_filmstrip.is_exact({"method": "kdtree", "exact": False})
    assert fig_filmstrip.is_exact({"method": "kdtree"})  # older traces: the fallback


def test_choose_pairs_exact_beside_fastest_approximate():
    summary = {"methods": [{"method": "lsh(tables=8)", "latency_us_mean": 40.0},
                           {"method": "decoupled", "latency_us_mean": 20.0},
                           {"method": "kdtree", "latency_us_mean": 150.0}]}
    traces = [t("lsh(tables=8)"), t("brute"), t("kdtree"), t("decoupled"), t("lsh(tables=8)", "s2")]
    pairs = fig_filmstrip.choose_pairs(traces, summary)
    assert [(scn, [x["method"] for x in ts]) for scn, ts in pairs] == [
        ("s1", ["kdtree", "decoupled"]),   # kdtree preferred over brute; decoupled the fastest approximate
        ("s2", ["lsh(tables=8)"])]         # no exact trace for s2: drawn alone, after the pairs


def test_edges_cover_all_16_joints_as_a_tree():
    edges = skeleton.edge_indices(skeleton.JOINTS)
    assert len(skeleton.JOINTS) == 16 and len(edges) == 15
    assert {i for e in edges for i in e} == set(range(16))
    with pytest.raises(ValueError, match="lacks canonical joints"):
        skeleton.edge_indices(skeleton.JOINTS[:-1])


def test_view_axis_follows_the_root_path():
    frames = np.zeros((10, 16, 3))
    frames[:, 0, 2] = np.linspace(0, 2, 10)          # root walks along +z
    assert skeleton.view_axis(frames, 0) == pytest.approx([0.0, 1.0], abs=1e-9)
    p = skeleton.project(frames, np.array([0.0, 1.0]))
    assert p[-1, 0] == pytest.approx([2.0, 0.0])     # horizontal = distance along z, height kept


def test_group_size_from_paired_groups_parameter():
    from reports.fig_tradeoff import group_size, parse_group_size
    assert parse_group_size("auto:4") == 4.0 and parse_group_size("3") == 3.0
    assert parse_group_size("0+5;1+7;2") == pytest.approx(5 / 3)
    assert parse_group_size("nonsense") != parse_group_size("nonsense")      # NaN
    assert group_size({"method": "decoupled", "build_params": {"sub": "kdtree"}}) == 1.0
    assert group_size({"method": "paired", "build_params": {"groups": "auto:2", "sub": "kdtree"}}) == 2.0


def test_key_frames_add_impact_when_the_pipeline_says_simulation():
    trace = {"frames": [[]] * 100, "phases": [{"name": "mocap", "start_frame": 0},
                                              {"name": "simulation", "start_frame": 20},
                                              {"name": "settle", "start_frame": 60},
                                              {"name": "blend", "start_frame": 80},
                                              {"name": "mocap", "start_frame": 90}]}
    # middles: (0+19)//2=9, 20+39//2=39, 60+19//2=69, 80+9//2=84, 90+9//2=94; impact = simulation's start
    assert fig_filmstrip.key_frames(trace) == [("mocap", 9), ("impact", 20), ("simulation", 39),
                                               ("settle", 69), ("blend", 84), ("mocap", 94)]


def test_choose_pairs_prefers_an_approximate_transition_that_did_not_fail():
    summary = {"methods": [{"method": "lsh", "latency_us_mean": 10.0}, {"method": "bbd(eps=0.2)",
                                                                         "latency_us_mean": 30.0}],
               "scenarios": [{"method": "lsh", "scenario_id": "s1", "success": False},
                             {"method": "bbd(eps=0.2)", "scenario_id": "s1", "success": True}]}
    pairs = fig_filmstrip.choose_pairs([t("kdtree"), t("lsh"), t("bbd(eps=0.2)")], summary)
    assert [x["method"] for x in pairs[0][1]] == ["kdtree", "bbd(eps=0.2)"]


def test_failure_reasons_are_grouped_by_kind():
    from reports.fig_transitions import failure_counts, reason_kind
    assert reason_kind("exploding: joint left_elbow separated by 0.117619 m at 0.58 s") == "exploding"
    assert reason_kind("settle residual 17.597006 cm over 10.000000 cm") == "settle residual # cm over # cm"
    assert reason_kind("") == "unknown" and reason_kind(None) == "unknown"
    summary = {"methods": [{"method": "kdtree", "latency_us_mean": 5}],
               "scenarios": [{"method": "kdtree", "success": False, "failure_reason": "ground penetration 5.3 cm"},
                             {"method": "kdtree", "success": False, "failure_reason": "ground penetration 6.1 cm"},
                             {"method": "kdtree", "success": True, "failure_reason": ""}]}
    assert failure_counts(summary) == {"kdtree": {"ground penetration # cm": 2}}


def test_choose_pairs_shows_a_standing_push_a_walking_hit_and_a_fall_first():
    summary = {"methods": [], "scenarios": [{"method": "kdtree", "scenario_id": s, "kind": k} for s, k in
                                            (("s0", "stand-push"), ("s1", "walk-hit"), ("s2", "action-hit"),
                                             ("s3", "fall"))]}
    traces = [dict(t(m), scenario_id=s) for s in ("s0", "s1", "s2", "s3") for m in ("kdtree", "lsh")]
    assert [scn for scn, _ in fig_filmstrip.choose_pairs(traces, summary)] == ["s0", "s1", "s3"]
