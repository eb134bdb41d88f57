"""Pictures of transitions from trace files: a filmstrip of stick figures (one column per phase: mocap →
impact → ragdoll → settle → blend → mocap) with exact search beside a fast approximate method, and an
animated GIF of the same pair.

Input: traces {method, scenario_id, fps, joints[16], phases[{name, start_frame}], frames[T][16][3]} in
metres, y up. Side view: horizontal = the ground direction the root travels most, vertical = height.
Pair choice per scenario: "exact" = a kdtree (else brute, bbd, ...) trace without eps > 0; "approximate" = the other traced
method with the lowest mean search latency in summary.json whose scenario did not fail (if all failed,
the one whose trace shows most phases; alphabetical when there is no summary).
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter

from . import durable, skeleton
from .load import _number, method_list
from .plotting import plt, save, slug

# Whether a method is exact comes from the registry: traces carry "exact" (MethodTraits). This list only
# orders the exact traces (the seed compares with a kd-tree first) and, for trace files written before
# they carried the trait, says which methods are exact at their defaults (eps = 0).
EXACT_HEADS = ("kdtree", "brute", "bbd", "nanoflann", "flann-kdtree", "faiss-flat")
_LEFT_EDGES = {i for i, (a, b) in enumerate(skeleton.EDGES) if b in skeleton.LEFT}
MAX_GIF_FRAMES = 120
MAX_SCENARIOS = 3
PICTURE_KINDS = ("stand-push", "walk-hit", "fall")


def head(method: str) -> str:
    return str(method).split("(")[0].strip()


def is_exact(trace) -> bool:
    """A trace's own "exact" field (written from the registry's traits). Older traces, or a bare method
    string: one of EXACT_HEADS without a positive eps parameter (an eps > 0 kd-tree or bbd-tree is
    approximate)."""
    if isinstance(trace, dict):
        if isinstance(trace.get("exact"), bool):
            return trace["exact"]
        trace = trace.get("method", "")
    m = str(trace)
    if head(m) not in EXACT_HEADS:
        return False
    for part in m[m.find("(") + 1: m.rfind(")")].split(",") if "(" in m else []:
        k, _, v = part.partition("=")
        if k.strip() == "eps" and _number(v) > 0:
            return False
    return True


def _preference(trace):
    h = head(trace["method"])
    return (EXACT_HEADS.index(h) if h in EXACT_HEADS else len(EXACT_HEADS), str(trace["method"]))


def choose_pairs(traces, summary):
    """[(scenario_id, [exact_trace, approx_trace])], or single traces [(id, [trace])] when a scenario has
    no exact/approximate pair. The approximate trace is the fastest one whose scenario did not fail
    (when all failed: the one showing most phases, then the fastest). Pairs first; at most
    MAX_SCENARIOS scenarios."""
    latency = {}
    for m in method_list(summary):
        latency[str(m["method"])] = _number(m.get("latency_us_mean"))
    by_scn = {}
    for t in traces:
        by_scn.setdefault(str(t["scenario_id"]), []).append(t)
    pairs, singles = [], []
    # The pictures first: a standing push, a walking hit and a fall (kinds from summary.json).
    kind = {str(r.get("scenario_id")): str(r.get("kind") or "") for r in (summary or {}).get("scenarios") or []}
    for scn in sorted(by_scn, key=lambda x: (PICTURE_KINDS.index(kind[x]) if kind.get(x) in PICTURE_KINDS
                                             else len(PICTURE_KINDS), x)):
        ts = sorted(by_scn[scn], key=lambda t: str(t["method"]))
        exact = sorted((t for t in ts if is_exact(t)), key=_preference)
        approx = [t for t in ts if not is_exact(t)]
        if exact and approx:
            def rank(t):
                lat = latency.get(str(t["method"]), math.inf)
                ok = _outcome(summary, t["method"], scn).get("success") is not False
                # a failed scenario's trace may stop early: prefer traces that show more phases
                return (not ok, -len(t.get("phases") or []), lat if math.isfinite(lat) else math.inf,
                        str(t["method"]))
            pairs.append((scn, [exact[0], min(approx, key=rank)]))
        else:
            singles.append((scn, ts[:2]))
    return (pairs + singles)[:MAX_SCENARIOS]


def _frames(trace) -> np.ndarray:
    return np.asarray(trace["frames"], dtype=float)


def phase_at(trace, frame: int) -> str:
    name = ""
    for p in sorted(trace.get("phases") or [], key=lambda p: _number(p.get("start_frame"))):
        if _number(p.get("start_frame")) <= frame:
            name = str(p.get("name"))
    return name


SIM_PHASES = ("ragdoll", "simulation", "sim", "physics")


def key_frames(trace):
    """[(label, frame index)]: the middle frame of each phase, in phase order. When the trace has no
    'impact' phase, the first frame of its simulation phase is added as 'impact' (the pipeline may call
    the whole simulated stretch 'simulation')."""
    T = len(trace["frames"])
    phases = sorted(trace.get("phases") or [], key=lambda p: _number(p.get("start_frame")))
    names = [str(p.get("name")) for p in phases]
    out = []
    for i, p in enumerate(phases):
        start = int(_number(p.get("start_frame")))
        end = int(_number(phases[i + 1]["start_frame"])) if i + 1 < len(phases) else T
        start, end = max(0, min(start, T - 1)), max(1, min(end, T))
        if names[i] in SIM_PHASES and "impact" not in names:
            out.append(("impact", start))
        out.append((names[i], min(T - 1, start + max(0, end - start - 1) // 2)))
    return out or [("all", T // 2)]


def _outcome(summary, method, scenario):
    """The scenario record of summary.json for (method, scenario), or {}."""
    for s in (summary or {}).get("scenarios") or []:
        if str(s.get("method")) == str(method) and str(s.get("scenario_id")) == str(scenario):
            return s
    return {}


def _draw(ax, pose2d, edges, color):
    """Bones of one pose; left-side bones (second half of each limb pair in EDGES order) drawn lighter."""
    for i, (a, b) in enumerate(edges):
        ax.plot(pose2d[[a, b], 0], pose2d[[a, b], 1], "-", color=color, lw=1.6, solid_capstyle="round",
                alpha=0.45 if i in _LEFT_EDGES else 1.0)
    ax.plot(pose2d[:, 0], pose2d[:, 1], "o", color=color, ms=1.8)


def _setup(traces):
    """Per trace: (projected frames (T,J,2), bone index pairs, root index); shared vertical limits."""
    prepared = []
    for t in traces:
        fr = _frames(t)
        joints = list(t["joints"])
        root = joints.index("root")
        axis = skeleton.view_axis(fr, root)
        prepared.append((skeleton.project(fr, axis), skeleton.edge_indices(joints), root))
    lo = min(float(p[0][..., 1].min()) for p in prepared)
    hi = max(float(p[0][..., 1].max()) for p in prepared)
    lo, hi = min(lo, 0.0) - 0.05, hi + 0.1
    return prepared, (lo, hi)


def filmstrip(scenario, traces, out_dir, summary=None):
    prepared, (lo, hi) = _setup(traces)
    half = 0.6 * (hi - lo)
    cols = max(len(key_frames(t)) for t in traces)
    fig, axes = plt.subplots(len(traces), cols, figsize=(1.9 * cols, 2.4 * len(traces)), squeeze=False)
    rows = []
    for r, (t, (p2, edges, root)) in enumerate(zip(traces, prepared)):
        kf = key_frames(t)
        fps = _number(t.get("fps"))
        outcome = _outcome(summary, t["method"], scenario)
        failed = outcome.get("success") is False
        label = textwrap.fill(f"{t['method']}" + (" (exact)" if is_exact(t) else " (approximate)")
                              + (" FAILED" if failed else ""), 24)
        for c in range(cols):
            ax = axes[r][c]
            ax.set_aspect("equal")
            ax.set_xticks([]), ax.set_yticks([])
            if c >= len(kf):
                ax.axis("off")
                continue
            name, f = kf[c]
            cx = float(p2[f, root, 0])
            ax.axhline(0.0, color="#999999", lw=0.8)
            _draw(ax, p2[f], edges, "#1f77b4" if r == 0 else "#d62728")
            ax.set_xlim(cx - half, cx + half)
            ax.set_ylim(lo, hi)
            t_s = f"  t={f / fps:.2f}s" if math.isfinite(fps) and fps > 0 else ""
            ax.set_title(f"{name}\nframe {f}{t_s}", fontsize=7)
            if c == 0:
                ax.set_ylabel(label, fontsize=7)
        rows.append({"method": str(t["method"]), "exact": is_exact(t), "file": t["_file"],
                     "phases": [k[0] for k in kf], "frames": [k[1] for k in kf],
                     "success": outcome.get("success"), "failure_reason": outcome.get("failure_reason") or None})
    fig.suptitle(f"Scenario {scenario}: stick figures at impact and at the middle of each phase", fontsize=9)
    name = save(fig, out_dir, f"filmstrip_{slug(scenario)}.png")
    return {"id": f"filmstrip:{scenario}", "file": name, "kind": "filmstrip", "scenario": scenario,
            "title": f"Transition filmstrip — scenario {scenario}",
            "caption": ("Oblique side view (horizontal: the direction the character travels most; vertical: "
                        "height, ground at 0; left limbs lighter). Rows: " + "; ".join(
                            x["method"] + (f" — failed: {x['failure_reason']}" if x["success"] is False else
                                           " — succeeded" if x["success"] else "") for x in rows) + "."),
            "series": {"rows": rows}}


def animation(scenario, traces, out_dir):
    prepared, (lo, hi) = _setup(traces)
    half = 0.6 * (hi - lo)
    T = max(len(t["frames"]) for t in traces)
    stride = max(1, math.ceil(T / MAX_GIF_FRAMES))
    frame_ids = list(range(0, T, stride))
    fps_in = _number(traces[0].get("fps"))
    fps = max(1.0, (fps_in if math.isfinite(fps_in) and fps_in > 0 else 30.0) / stride)
    fig, axes = plt.subplots(1, len(traces), figsize=(2.6 * len(traces), 2.8), squeeze=False, dpi=70)
    axes = axes[0]
    artists = []
    for ax, t, (p2, edges, root) in zip(axes, traces, prepared):
        ax.set_aspect("equal")
        ax.set_xticks([]), ax.set_yticks([])
        ax.set_ylim(lo, hi)
        ax.axhline(0.0, color="#999999", lw=0.8)
        color = "#1f77b4" if ax is axes[0] else "#d62728"
        lines = [ax.plot([], [], "-", lw=1.8, color=color, alpha=0.45 if i in _LEFT_EDGES else 1.0)[0]
                 for i in range(len(edges))]
        title = ax.set_title("", fontsize=7)
        artists.append((ax, t, p2, edges, root, lines, title))

    def update(i):
        f_req = frame_ids[i]
        out = []
        for ax, t, p2, edges, root, lines, title in artists:
            f = min(f_req, len(p2) - 1)
            for ln, (a, b) in zip(lines, edges):
                ln.set_data(p2[f, [a, b], 0], p2[f, [a, b], 1])
            cx = float(p2[f, root, 0])
            ax.set_xlim(cx - half, cx + half)
            title.set_text(f"{t['method']}\n{phase_at(t, f)}  frame {f}")
            out += lines + [title]
        return out

    anim = FuncAnimation(fig, update, frames=len(frame_ids), blit=False)
    name = f"transition_{slug(scenario)}.gif"
    try:
        durable.write_with(f"{out_dir}/{name}", lambda tmp: anim.save(tmp, writer=PillowWriter(fps=fps)))
    finally:
        plt.close(fig)
    return {"id": f"animation:{scenario}", "file": name, "kind": "animation", "scenario": scenario,
            "title": f"Transition animation — scenario {scenario}",
            "caption": f"Same pair as the filmstrip, every {stride} frame(s) at {fps:.3g} frames/s.",
            "series": {"methods": [str(t["method"]) for t in traces], "frames": frame_ids, "stride": stride,
                       "fps": fps}}


def transition_pictures(traces, summary, out_dir):
    """Returns (figures, notes)."""
    figs, notes = [], []
    for scenario, ts in choose_pairs(traces, summary):
        if len(ts) < 2 or not is_exact(ts[0]):
            notes.append(f"scenario {scenario}: traces only for {', '.join(str(t['method']) for t in ts)}, "
                         "no exact/approximate pair; drawn as traced")
        try:
            figs.append(filmstrip(scenario, ts, out_dir, summary))
            figs.append(animation(scenario, ts, out_dir))
        except ValueError as e:
            notes.append(f"scenario {scenario}: {e}; not drawn")
    return figs, notes
