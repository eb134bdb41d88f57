"""The stepping picture from a hand-made trace: which frames it reads, touchdowns counted, no picture
without steps."""

import json
import os

import pytest

from reports import fig_stepping, skeleton


def trace(steps=1):
    """12 frames: 2 of mocap (balance null), 10 simulated. The right foot lifts at frame 4 and lands at 8
    at (1.4, 0, 0.5), planned at (1.42, 0.07, 0.5); the capture point walks from (1.0, 0.1) to (1.45, 0.5)."""
    joints = list(skeleton.JOINTS)
    la, ra = joints.index("l_ankle"), joints.index("r_ankle")
    frames, cp, feet, target = [], [], [], []
    for f in range(12):
        pose = [[1.0, 0.9, 0.0] for _ in joints]
        pose[la] = [1.0, 0.07, -0.1]
        pose[ra] = [1.0 + 0.1 * max(0, f - 4), 0.07, 0.1 + 0.1 * max(0, min(f, 8) - 4)] if f < 8 else [1.4, 0.07, 0.5]
        frames.append(pose)
        sim = f >= 2
        cp.append([1.0 + 0.05 * (f - 2), 0.1 + 0.045 * (f - 2)] if sim else None)
        feet.append([True, not (4 <= f < 8)] if sim else None)
        target.append([1.42, 0.07, 0.5] if 4 <= f < 8 else None)
    return {"method": "brute", "scenario_id": "s1-000_jump_tend_d270_m30_chest", "fps": 60, "joints": joints,
            "frames": frames, "balance": {"capture_point": cp, "feet_down": feet, "step_target": target, "steps": steps}}


def test_series_reads_the_simulated_frames_only():
    cps, feet, targets = fig_stepping.stepping_series(trace())
    assert [i for i, _, _ in cps] == list(range(2, 12))
    assert cps[0][1:] == (1.0, 0.1)
    assert feet[0] is None and feet[4] == (True, False) and feet[8] == (True, True)
    assert [i for i, _, _ in targets] == [4, 5, 6, 7] and targets[0][1:] == (1.42, 0.5)


def test_no_picture_without_steps_or_balance():
    assert fig_stepping.stepping_series(trace(steps=0)) is None
    old = trace()
    del old["balance"]
    assert fig_stepping.stepping_series(old) is None
    figs, notes = fig_stepping.stepping_pictures([trace(steps=0), old], "unused")
    assert figs == [] and notes == []


def test_figure_counts_the_touchdown(tmp_path):
    figs, notes = fig_stepping.stepping_pictures([trace(), trace()], str(tmp_path))  # one per scenario
    assert notes == [] and len(figs) == 1
    f = figs[0]
    assert os.path.getsize(tmp_path / f["file"]) > 1000
    assert f["series"]["touchdowns"] == 1  # the right foot's landing at frame 8
    assert f["series"]["capture_points"] == 10 and f["series"]["targets"] == 4 and f["series"]["steps"] == 1
    json.dumps(f)  # figures.json material
