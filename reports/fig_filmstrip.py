"""Pictures of transitions from trace files: a filmstrip of stick figures (one column per phase: mocap →
impact → ragdoll → settle → blend → mocap) with exact search beside a fast approximate method, and an
animated GIF of the same pair.

Input: traces {method, scenario_id, fps, joints[16], phases[{name, start_frame}], frames[T][16][3]} in
metres, y up. Side view: horizontal = the ground direction the root travels most, vertical = height.
World-fixed camera: the view holds still while the whole body stays in its middle 90% and moves only as
far as needed when a joint leaves it, so sliding, drifting and stopping show against the ground grid (0.5 m lines).
Feet: ankles drawn as dots; a planted ankle (below 0.12 m, slower than 0.5 m/s on the ground) leaves a
footprint on the ground line, kept for the rest of the strip, so a sliding "planted" foot smears.
Under each row, with schema-2 traces (body and clip root tracks), a strip chart of root speed and root height
for the body and for the clip it joins, with the hand-off (settle), hand-back (blend) and blend end marked; a
pop, a float or a statue shows there. Older traces have no strip chart.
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
MAX_FAILURE_SETS = 6   # picture sets added beyond MAX_SCENARIOS, one per failure reason not yet pictured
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
    # The pictures first: a standing push, a walking hit and a fall (kinds from summary.json), the
    # kinds in turn (every kind's first scenario, then every kind's second, ...), so many traces of one
    # kind never crowd out the others.
    kind = {str(r.get("scenario_id")): str(r.get("kind") or "") for r in (summary or {}).get("scenarios") or []}
    kind_rank = lambda x: PICTURE_KINDS.index(kind[x]) if kind.get(x) in PICTURE_KINDS else len(PICTURE_KINDS)  # noqa: E731
    nth, seen = {}, {}
    for scn in sorted(by_scn, key=lambda x: (kind_rank(x), x)):
        nth[scn] = seen.get(kind.get(scn), 0)
        seen[kind.get(scn)] = nth[scn] + 1
    for scn in sorted(by_scn, key=lambda x: (nth[x], kind_rank(x), x)):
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
    ordered = pairs + singles
    chosen = ordered[:MAX_SCENARIOS]
    # Then one picture set per failure reason not shown yet (reason kinds as the failure table counts them).
    from .fig_transitions import reason_kind

    def reasons(item):
        scn, ts = item
        return {reason_kind(o.get("failure_reason")) for t in ts
                for o in [_outcome(summary, t["method"], scn)] if o.get("success") is False}
    shown = set().union(*(reasons(c) for c in chosen)) if chosen else set()
    for item in ordered[MAX_SCENARIOS:]:
        if len(chosen) >= MAX_SCENARIOS + MAX_FAILURE_SETS:
            break
        new = reasons(item) - shown
        if new:
            chosen.append(item)
            shown |= new
    return chosen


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


KEEP = 0.9            # the body may wander over this share of the half-width before the camera follows
GRID_M = 0.5          # ground grid spacing, metres
VIEW_HALF_M = 1.2     # at least this half-width, so a body lying full length fits
FOOT_HEIGHT_M = 0.12  # below this an ankle is on the ground (as foot_skate_cm's threshold)
FOOT_SPEED_MPS = 0.5  # ... and planted when it also moves slower than this


def camera_centres(xs, half, keep=KEEP):
    """Horizontal camera centre per frame. `xs`: per frame a position, or the (lowest, highest) horizontal
    position of the body's joints. Fixed where the first frame is, moved only as far as needed to keep the
    body within keep × half of the centre (a body wider than that keeps its lower edge in view)."""
    out, c = [], None
    for x in xs:
        lo, hi = (float(x[0]), float(x[1])) if isinstance(x, (tuple, list, np.ndarray)) else (float(x), float(x))
        if c is None:
            c = 0.5 * (lo + hi)
        if hi > c + keep * half:
            c = hi - keep * half
        if lo < c - keep * half:
            c = lo + keep * half
        out.append(c)
    return out


def footprints(p2, joints, fps):
    """Per frame, the planted ankles' ground positions (projected x): [(frame, x)], in frame order."""
    idx = [joints.index(j) for j in ("l_ankle", "r_ankle") if j in joints]
    dt = 1.0 / fps if math.isfinite(fps) and fps > 0 else 1.0 / 60
    out = []
    for f in range(1, len(p2)):
        for a in idx:
            h = float(p2[f, a, 1])
            speed = abs(float(p2[f, a, 0] - p2[f - 1, a, 0])) / dt
            if h < FOOT_HEIGHT_M and speed < FOOT_SPEED_MPS:
                out.append((f, float(p2[f, a, 0])))
    return out


def _ground(ax, lo_x, hi_x):
    ax.axhline(0.0, color="#777777", lw=0.9)
    g = math.floor(lo_x / GRID_M) * GRID_M
    while g <= hi_x:
        ax.axvline(g, color="#cccccc", lw=0.5, zorder=0)
        g += GRID_M


def _speed(v):
    return math.sqrt(sum(float(c) ** 2 for c in v)) if isinstance(v, (list, tuple)) and len(v) == 3 and all(
        isinstance(c, (int, float)) for c in v) else math.nan


def strip_series(trace):
    """Root speed and height per frame for the body and the clip (schema 2), and the phase marks; None when
    the trace has no body track."""
    body = trace.get("body")
    if not isinstance(body, dict) or not isinstance(body.get("root_velocity"), list):
        return None
    clip = trace.get("clip") if isinstance(trace.get("clip"), dict) else {}
    fps = _number(trace.get("fps"))
    fps = fps if math.isfinite(fps) and fps > 0 else 60.0
    T = len(trace["frames"])

    def track(d, key, fn):
        vals = d.get(key) if isinstance(d.get(key), list) else []
        return [fn(vals[i]) if i < len(vals) and vals[i] is not None else math.nan for i in range(T)]

    phases = sorted(trace.get("phases") or [], key=lambda p: _number(p.get("start_frame")))
    names = [str(p.get("name")) for p in phases]
    marks = {}
    for label, name in (("hand-off", "settle"), ("hand-back", "blend")):
        if name in names:
            marks[label] = _number(phases[names.index(name)]["start_frame"]) / fps
    if "blend" in names and names.index("blend") + 1 < len(names):
        marks["blend end"] = _number(phases[names.index("blend") + 1]["start_frame"]) / fps
    return {"time_s": [i / fps for i in range(T)],
            "body_speed": track(body, "root_velocity", _speed), "clip_speed": track(clip, "root_velocity", _speed),
            "body_height": track(body, "root_height", _number), "clip_height": track(clip, "root_height", _number),
            "marks": marks}


def _strip_chart(ax, st):
    t = st["time_s"]
    ax.plot(t, st["body_speed"], "-", color="#1f1f1f", lw=1.1, label="body root speed (m/s)")
    ax.plot(t, st["clip_speed"], "--", color="#1f1f1f", lw=1.0, label="clip root speed")
    ax2 = ax.twinx()
    ax2.plot(t, st["body_height"], "-", color="#2ca02c", lw=1.1, label="body root height (m)")
    ax2.plot(t, st["clip_height"], "--", color="#2ca02c", lw=1.0, label="clip root height")
    ax.set_ylabel("speed m/s", fontsize=7)
    ax2.set_ylabel("height m", fontsize=7, color="#2ca02c")
    ax.tick_params(labelsize=6)
    ax2.tick_params(labelsize=6, colors="#2ca02c")
    for label, x in st["marks"].items():
        if math.isfinite(x):
            ax.axvline(x, color="#d62728", lw=0.8, ls=":")
            ax.annotate(label, (x, 1.0), xycoords=("data", "axes fraction"), fontsize=6, color="#d62728",
                        ha="left", va="top", rotation=90)
    ax.set_xlim(t[0] if t else 0, t[-1] if t else 1)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=6, loc="upper left", bbox_to_anchor=(1.06, 1.0), frameon=False)
    ax.set_xlabel("time s", fontsize=7)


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
    half = max(0.6 * (hi - lo), VIEW_HALF_M)
    cols = max(len(key_frames(t)) for t in traces)
    strips = [strip_series(t) for t in traces]
    heights = []
    for st in strips:
        heights += [2.4] + ([1.3] if st is not None else [])
    fig = plt.figure(figsize=(1.9 * cols + 1.6, sum(heights)))
    gs = fig.add_gridspec(len(heights), cols, height_ratios=heights, hspace=0.45)
    axes, strip_axes, at = [], [], 0
    for st in strips:
        axes.append([fig.add_subplot(gs[at, c]) for c in range(cols)])
        strip_axes.append(fig.add_subplot(gs[at + 1, :]) if st is not None else None)
        at += 2 if st is not None else 1
    rows = []
    for r, (t, (p2, edges, root)) in enumerate(zip(traces, prepared)):
        kf = key_frames(t)
        fps = _number(t.get("fps"))
        centres = camera_centres(list(zip(p2[..., 0].min(axis=1), p2[..., 0].max(axis=1))), half)
        prints = footprints(p2, list(t["joints"]), fps)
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
            cx = centres[f]
            _ground(ax, cx - half, cx + half)
            seen = [x for pf, x in prints if pf <= f]
            if seen:
                ax.plot(seen, [0.0] * len(seen), "|", color="#8c564b", ms=4, alpha=0.6)
            _draw(ax, p2[f], edges, "#1f77b4" if r == 0 else "#d62728")
            ankles = [list(t["joints"]).index(j) for j in ("l_ankle", "r_ankle")]
            planted = {x for pf, x in prints if pf == f}
            for a in ankles:
                on = float(p2[f, a, 0]) in planted
                ax.plot(p2[f, a, 0], p2[f, a, 1], "s" if on else "o", ms=4.5 if on else 3,
                        color="#8c564b" if on else "#444444")
            ax.set_xlim(cx - half, cx + half)
            ax.set_ylim(lo, hi)
            t_s = f"  t={f / fps:.2f}s" if math.isfinite(fps) and fps > 0 else ""
            ax.set_title(f"{name}\nframe {f}{t_s}", fontsize=7)
            if c == 0:
                ax.set_ylabel(label, fontsize=7)
        st = strips[r]
        if st is not None:
            _strip_chart(strip_axes[r], st)
        rows.append({"method": str(t["method"]), "exact": is_exact(t), "file": t["_file"],
                     "phases": [k[0] for k in kf], "frames": [k[1] for k in kf],
                     "camera": [centres[k[1]] for k in kf], "root_x": [float(p2[k[1], root, 0]) for k in kf],
                     "body_x": [[float(p2[k[1], :, 0].min()), float(p2[k[1], :, 0].max())] for k in kf],
                     "half_width": half, "footprints": len(prints),
                     "strip": None if st is None else {"marks": st["marks"],
                                                       "body_speed_max": max((v for v in st["body_speed"]
                                                                              if math.isfinite(v)), default=None)},
                     "success": outcome.get("success"), "failure_reason": outcome.get("failure_reason") or None})
    fig.suptitle(f"Scenario {scenario}: stick figures at impact and at the middle of each phase", fontsize=9)
    name = save(fig, out_dir, f"filmstrip_{slug(scenario)}.png")
    return {"id": f"filmstrip:{scenario}", "file": name, "kind": "filmstrip", "scenario": scenario,
            "title": f"Transition filmstrip — scenario {scenario}",
            "caption": ("Oblique side view (horizontal: the direction the character travels most; vertical: "
                        "height, ground at 0 with a 0.5 m grid; left limbs lighter). The camera is fixed to the "
                        "ground and follows only when the body nears the edge; brown ticks are footprints of planted "
                        "ankles (squares: planted now). Under a row: root speed and height of the body (solid) and "
                        "of the clip it joins (dashed), hand-off, hand-back and blend end marked. Rows: " + "; ".join(
                            x["method"] + (f" — failed: {x['failure_reason']}" if x["success"] is False else
                                           " — succeeded" if x["success"] else "") for x in rows) + "."),
            "series": {"rows": rows}}


def animation(scenario, traces, out_dir):
    prepared, (lo, hi) = _setup(traces)
    half = max(0.6 * (hi - lo), VIEW_HALF_M)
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
        xs = p2[:, root, 0]
        _ground(ax, float(xs.min()) - 2 * half, float(xs.max()) + 2 * half)
        color = "#1f77b4" if ax is axes[0] else "#d62728"
        lines = [ax.plot([], [], "-", lw=1.8, color=color, alpha=0.45 if i in _LEFT_EDGES else 1.0)[0]
                 for i in range(len(edges))]
        title = ax.set_title("", fontsize=7)
        artists.append((ax, t, p2, edges, root, lines, title,
                        camera_centres(list(zip(p2[..., 0].min(axis=1), p2[..., 0].max(axis=1))), half)))

    def update(i):
        f_req = frame_ids[i]
        out = []
        for ax, t, p2, edges, root, lines, title, centres in artists:
            f = min(f_req, len(p2) - 1)
            for ln, (a, b) in zip(lines, edges):
                ln.set_data(p2[f, [a, b], 0], p2[f, [a, b], 1])
            cx = centres[f]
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
