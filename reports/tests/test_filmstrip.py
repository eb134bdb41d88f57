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


# ---------------------------------------------------------------- world-fixed camera, feet, strip chart

def test_camera_holds_still_and_follows_only_at_the_edge():
    half = 1.0
    xs = [0.0, 0.2, 0.5, 0.69, 0.9, 1.5, 1.4, -0.5]
    c = fig_filmstrip.camera_centres(xs, half, keep=0.7)
    assert c[:4] == [0.0] * 4                       # inside 0.7 of the half-width: no movement at all
    assert c[4] == pytest.approx(0.2) and c[5] == pytest.approx(0.8)   # then just enough to keep it in view
    assert c[6] == pytest.approx(0.8)               # a step back inside the band: the camera stays
    assert c[7] == pytest.approx(0.2)
    assert all(abs(x - cc) <= 0.7 * half + 1e-12 for x, cc in zip(xs, c))
    # Body extents: the whole body is kept in view, not only one point of it.
    c = fig_filmstrip.camera_centres([(-0.3, 0.3), (0.0, 1.5), (0.2, 1.6)], half)
    assert c[0] == 0.0 and c[1] == pytest.approx(1.5 - 0.9) and c[2] == pytest.approx(1.6 - 0.9)


def walking_trace(T=120, fps=60.0, pop_at=None, schema2=True):
    """A stick figure whose root moves at 1 m/s along x; its left ankle is planted for the first 30 frames
    (then slides), the right one swings in the air. With pop_at, the body's root speed jumps by 3 m/s there."""
    J = list(skeleton.JOINTS)
    frames = np.zeros((T, 16, 3))
    for f in range(T):
        x = f / fps
        for j, name in enumerate(J):
            frames[f, j] = [x, 0.9 if name in ("root", "chest") else 0.5, 0.1 * (j % 3)]
        frames[f, J.index("head"), 1] = 1.6
        frames[f, J.index("l_ankle")] = [0.3 if f < 30 else x, 0.05, 0.0]
        frames[f, J.index("r_ankle")] = [x + 0.2, 0.3, 0.1]
    trace = {"method": "brute", "scenario_id": "w", "fps": fps, "joints": J, "exact": True, "_file": "w.json",
             "phases": [{"name": "mocap", "start_frame": 0}, {"name": "ragdoll", "start_frame": 20},
                        {"name": "settle", "start_frame": 50}, {"name": "blend", "start_frame": 80},
                        {"name": "mocap", "start_frame": 100}],
             "frames": frames.tolist()}
    if schema2:
        v = [[1.0, 0.0, 0.0] for _ in range(T - 1)] + [None]
        if pop_at is not None:
            v[pop_at] = [4.0, 0.0, 0.0]
        trace["body"] = {"root_velocity": v, "root_height": [0.9] * T, "lowest": [0.0] * T}
        trace["clip"] = {"root_velocity": [None] * 50 + [[1.0, 0.0, 0.0]] * (T - 51) + [None],
                         "root_height": [None] * 50 + [0.9] * (T - 50), "lowest": [None] * 50 + [0.0] * (T - 50)}
    return trace


def test_footprints_mark_planted_ankles_only():
    t = walking_trace()
    p2 = skeleton.project(np.asarray(t["frames"]), np.array([1.0, 0.0]))
    prints = fig_filmstrip.footprints(p2, t["joints"], 60.0)
    assert prints and {f for f, _ in prints} == set(range(1, 30))   # the left ankle while it stays put
    assert {round(x, 6) for _, x in prints} == {0.3}                # at its one place on the ground


def test_strip_chart_series_show_the_pop_and_mark_the_phases():
    st = fig_filmstrip.strip_series(walking_trace(pop_at=80))
    assert st["marks"] == {"hand-off": pytest.approx(50 / 60), "hand-back": pytest.approx(80 / 60),
                           "blend end": pytest.approx(100 / 60)}
    assert max(v for v in st["body_speed"] if v == v) == pytest.approx(4.0)   # the pop at the hand-back
    assert st["body_speed"][80] == pytest.approx(4.0)
    assert all(v != v for v in st["clip_speed"][:50])                 # the clip is unknown before the settle
    assert fig_filmstrip.strip_series(walking_trace(schema2=False)) is None   # schema 1: no strip, no error


def test_filmstrip_with_a_world_fixed_camera_and_a_strip_chart(tmp_path):
    t = walking_trace(pop_at=80)
    fig = fig_filmstrip.filmstrip("w", [t], str(tmp_path))
    row = fig["series"]["rows"][0]
    assert (tmp_path / fig["file"]).is_file()
    # the root moves 2 m over the strip; the camera did not re-centre on it in every column
    assert any(abs(c - x) > 1e-6 for c, x in zip(row["camera"], row["root_x"]))
    h = row["half_width"]
    assert all(c - h <= lo and hi <= c + h for c, (lo, hi) in zip(row["camera"], row["body_x"]))  # all in view
    assert row["camera"][0] == row["camera"][1]   # the body moved within the view: the camera did not
    assert row["footprints"] == 29
    assert row["strip"]["body_speed_max"] == pytest.approx(4.0)
    assert set(row["strip"]["marks"]) == {"hand-off", "hand-back", "blend end"}
    old = fig_filmstrip.filmstrip("w", [walking_trace(schema2=False)], str(tmp_path))
    assert old["series"]["rows"][0]["strip"] is None


def test_pictures_take_the_kinds_in_turn_and_one_set_per_failure_reason():
    kinds = {"p1": "stand-push", "p2": "stand-push", "p3": "stand-push", "w1": "walk-hit", "f1": "fall",
             "f2": "fall", "f3": "fall"}
    fail = {"f2": "fell: root below 0.3 m", "p3": "settle residual 17.6 cm over 10 cm", "f3": "fell: at 2.1 s"}
    summary = {"methods": [{"method": "lsh", "latency_us_mean": 10.0}, {"method": "brute", "latency_us_mean": 90.0}],
               "scenarios": [{"scenario_id": s, "kind": k, "method": m,
                              "success": not (m == "lsh" and s in fail), "failure_reason": fail.get(s) if m == "lsh" else None}
                             for s, k in kinds.items() for m in ("brute", "lsh")]}
    traces = [t(m, s) for s in kinds for m in ("brute", "lsh")]
    chosen = [scn for scn, _ in fig_filmstrip.choose_pairs(traces, summary)]
    # a standing push, a walking hit and a fall first (not three pushes), then one set per new reason:
    # f2 shows "fell", p3 "settle residual # cm over # cm"; f3 is another "fell" and is left out.
    assert chosen == ["p1", "w1", "f1", "f2", "p3"]
