"""A stepping recovery seen from above: the footprints, the capture point and the planned step targets.

Input: traces whose "balance" object (C++ trace_json) holds per frame the capture point [x, z] (null
outside the simulation up to the hand-off), which feet are down [left, right], and a swinging step's
planned ankle landing point [x, y, z] (null while no step swings). Frames: the 16 canonical joints,
metres, y up; the ground plane is (x, z).

Drawn per scenario with steps (one trace, the exact method's: every method shares the simulation up
to the hand-off): the path of the capture point (dots, fading from the impact on), each foot's ground
position while it is down (left blue, right orange; a foot's touchdowns as filled squares), the planned
landing points (crosses, joined to where the foot landed), and the centre of mass's ground track
(approximated by the root). Axes in metres, equal scale, so a step's length reads directly.
"""

from __future__ import annotations

import math

import numpy as np

from .plotting import plt, save, slug

LEFT_COLOR, RIGHT_COLOR, CP_COLOR = "#1f77b4", "#ff7f0e", "#2ca02c"
MAX_PICTURES = 2


def stepping_series(trace):
    """(capture points [(frame, x, z)], feet-down per frame [(l, r)] or None, step targets [(frame, x, z)]),
    or None when the trace has no balance object or took no step."""
    bal = trace.get("balance")
    if not isinstance(bal, dict) or not isinstance(bal.get("capture_point"), list):
        return None
    if not isinstance(bal.get("steps"), (int, float)) or bal["steps"] < 1:
        return None
    cps = [(i, float(p[0]), float(p[1])) for i, p in enumerate(bal["capture_point"])
           if isinstance(p, list) and len(p) == 2 and all(isinstance(c, (int, float)) for c in p)]
    feet = [tuple(bool(x) for x in f) if isinstance(f, list) and len(f) == 2 else None for f in bal.get("feet_down", [])]
    targets = [(i, float(p[0]), float(p[2])) for i, p in enumerate(bal.get("step_target", []))
               if isinstance(p, list) and len(p) == 3 and all(isinstance(c, (int, float)) for c in p)]
    return cps, feet, targets


def _joint(trace, name):
    joints = list(trace.get("joints", []))
    return joints.index(name) if name in joints else None


def stepping_figure(trace, out_dir):
    """One top-down figure of a trace's stepping recovery; returns its figure entry."""
    series = stepping_series(trace)
    if series is None:
        raise ValueError("no steps in this trace")
    cps, feet, targets = series
    frames = np.asarray(trace["frames"], dtype=float)
    la, ra, root = _joint(trace, "l_ankle"), _joint(trace, "r_ankle"), _joint(trace, "root")
    fig, ax = plt.subplots(figsize=(6.0, 5.0))
    sim = [i for i, _, _ in cps]
    first, last = (min(sim), max(sim)) if sim else (0, len(frames) - 1)
    if root is not None:
        track = frames[first:last + 1, root]
        ax.plot(track[:, 0], track[:, 2], color="#999999", lw=1.0, label="root (ground track)")
    if cps:
        c = np.array([[x, z] for _, x, z in cps])
        alpha = np.linspace(0.25, 1.0, len(c))
        ax.scatter(c[:, 0], c[:, 1], s=8, color=CP_COLOR, alpha=alpha, label="capture point", zorder=3)
    touchdowns = 0
    for idx, color, label, k in ((la, LEFT_COLOR, "left foot down", 0), (ra, RIGHT_COLOR, "right foot down", 1)):
        if idx is None:
            continue
        down = [i for i in range(first, min(last + 1, len(feet))) if feet[i] is not None and feet[i][k]]
        if down:
            p = frames[down, idx]
            ax.scatter(p[:, 0], p[:, 2], s=6, color=color, alpha=0.5, label=label)
        for i in down:
            if i > first and feet[i - 1] is not None and not feet[i - 1][k]:
                ax.scatter([frames[i, idx, 0]], [frames[i, idx, 2]], marker="s", s=40, color=color, zorder=4)
                touchdowns += 1
    if targets:
        t = np.array([[x, z] for _, x, z in targets])
        ax.scatter(t[-1:, 0], t[-1:, 1], marker="x", s=60, color="black", label="planned landing", zorder=5)
        # The plan at each touchdown: the last target of each run of consecutive frames.
        runs = [targets[i] for i in range(len(targets)) if i + 1 == len(targets) or targets[i + 1][0] != targets[i][0] + 1]
        for _, x, z in runs:
            ax.scatter([x], [z], marker="x", s=60, color="black", zorder=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.grid(True, color="#dddddd", lw=0.5)
    ax.legend(fontsize=7, loc="best")
    scenario = str(trace.get("scenario_id", "?"))
    steps = int(trace["balance"]["steps"])
    ax.set_title(f"Stepping recovery, seen from above: {scenario}", fontsize=9)
    name = save(fig, out_dir, f"stepping_{slug(scenario)}.png")
    return {"id": f"stepping:{scenario}", "file": name, "kind": "stepping", "scenario": scenario,
            "title": f"Stepping recovery — scenario {scenario}",
            "caption": (f"{steps} step(s) from the impact to the hand-off, from above. Green: the capture point "
                        "(fading in from the impact); blue / orange: the left / right ankle while that foot is down, "
                        "squares at touchdowns; black crosses: where each step was planned to land; grey: the root's "
                        "ground track."),
            "series": {"method": str(trace.get("method")), "steps": steps, "touchdowns": touchdowns,
                       "capture_points": len(cps), "targets": len(targets)}}


def stepping_pictures(traces, out_dir):
    """Returns (figures, notes): up to MAX_PICTURES scenarios with steps, one trace each."""
    figs, notes, seen = [], [], set()
    for t in traces:
        scenario = t.get("scenario_id")
        if scenario in seen or stepping_series(t) is None:
            continue
        seen.add(scenario)
        try:
            figs.append(stepping_figure(t, out_dir))
        except (ValueError, KeyError, IndexError) as e:
            notes.append(f"scenario {scenario}: {e}; stepping not drawn")
        if len(figs) >= MAX_PICTURES:
            break
    return figs, notes
