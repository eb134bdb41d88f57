"""The push benchmark (`posebench pushes`, docs/transitions.md "Stepping"): how hard a chest push the
balance layer survives, with capture-point stepping and without it, standing and walking; and the walks
unpushed, with the root assistance and without it.

Input: pushes.json (schema 1). "standing" rows: direction, magnitude_ns and per mode ("stepping",
"no_stepping") the starts held of runs; "standing_limits": per direction and mode the largest magnitude up
to which every magnitude held in >= settings.min_held starts; "walking" rows: direction, magnitude_ns,
gait phase at the impact and per mode held of runs; "walking_baseline" rows (absent in files written
before it): per walking clip the unpushed walks held "assisted" and "unassisted".

Shares are held / runs. Nothing is drawn for a mode or a group with no runs.
"""

from __future__ import annotations

import math
from collections import defaultdict

from .plotting import PALETTE, plt, save
from .tables import table

MODES = (("stepping", "stepping", "-"), ("no_stepping", "no stepping", "--"))
PHASES = ("double support", "early single support", "late single support", "flight")


def _held(group):
    """(held, runs) of one mode's group, (0, 0) when it is not a group."""
    if not isinstance(group, dict):
        return 0, 0
    held, runs = group.get("held"), group.get("runs")
    if not isinstance(held, int) or not isinstance(runs, int) or runs <= 0 or held < 0:
        return 0, 0
    return min(held, runs), runs


def standing_series(doc):
    """{direction: {mode: [(magnitude, held, runs)]}} in magnitude order."""
    out = defaultdict(lambda: defaultdict(list))
    for row in doc.get("standing", []):
        m = row.get("magnitude_ns")
        if not isinstance(m, (int, float)) or not isinstance(row.get("direction"), str):
            continue
        for mode, _, _ in MODES:
            held, runs = _held(row.get(mode))
            if runs:
                out[row["direction"]][mode].append((float(m), held, runs))
    return {d: {mode: sorted(v) for mode, v in modes.items()} for d, modes in out.items()}


def _walking_cells(doc):
    """({(magnitude, phase): {mode: [held, runs]}} summed over directions, the phases in gait order); a row
    without a phase name counts under phase None."""
    cells = defaultdict(lambda: {mode: [0, 0] for mode, _, _ in MODES})
    phases = []
    for row in doc.get("walking", []):
        m, ph = row.get("magnitude_ns"), row.get("phase")
        if not isinstance(m, (int, float)):
            continue
        ph = ph if isinstance(ph, str) else None
        if ph is not None and ph not in phases:
            phases.append(ph)
        for mode, _, _ in MODES:
            h, n = _held(row.get(mode))
            cells[(float(m), ph)][mode][0] += h
            cells[(float(m), ph)][mode][1] += n
    phases.sort(key=lambda p: PHASES.index(p) if p in PHASES else len(PHASES))
    return cells, phases


def walking_series(doc):
    """{mode: [(magnitude, held, runs)]} pooled over directions and gait phases, in magnitude order."""
    pooled = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    for (m, _), modes in _walking_cells(doc)[0].items():
        for mode, (h, n) in modes.items():
            pooled[mode][m][0] += h
            pooled[mode][m][1] += n
    return {mode: sorted((m, h, n) for m, (h, n) in by_m.items() if n) for mode, by_m in pooled.items()
            if any(n for _, n in by_m.values())}


def _settings(doc):
    return doc.get("settings") if isinstance(doc.get("settings"), dict) else {}


def _rule(doc):
    """"at least N of M" (the starts a standing magnitude must hold in), or None when the settings lack it."""
    st = _settings(doc)
    need, starts = st.get("min_held"), st.get("starts")
    return f"at least {need} of {starts}" if isinstance(need, int) and isinstance(starts, int) else None


def baseline_totals(doc):
    """{"assisted": (held, runs), "unassisted": (held, runs)} over every walking clip, or None."""
    rows = doc.get("walking_baseline", [])
    if not rows:
        return None
    out = {}
    for key in ("assisted", "unassisted"):
        held = runs = 0
        for row in rows:
            h, n = _held(row.get(key))
            held, runs = held + h, runs + n
        out[key] = (held, runs)
    return out if any(n for _, n in out.values()) else None


def _limit_text(v):
    return f"{v:g} N·s" if isinstance(v, (int, float)) and math.isfinite(v) else "—"


def sentences(doc):
    """The answer in a few sentences: the standing limits with and without stepping, what walking holds,
    and what the unpushed walks hold with and without the assistance."""
    out = []
    limits = doc.get("standing_limits", {})
    parts = []
    for d, lim in limits.items():
        if isinstance(lim, dict):
            parts.append(f"{d} {_limit_text(lim.get('stepping'))} ({_limit_text(lim.get('no_stepping'))})")
    if parts:
        rule = f" in {_rule(doc)} starts" if _rule(doc) else ""
        out.append("Standing, stepping holds chest pushes up to (without stepping, in brackets; every magnitude up to "
                   f"it held{rule}): " + "; ".join(parts) + ".")
    walk = walking_series(doc)
    st = walk.get("stepping", [])
    if st:
        nost = {m: (h, n) for m, h, n in walk.get("no_stepping", [])}
        cells, none_from = [], None
        for m, h, n in st:
            other = nost.get(m)
            if h == 0 and (other is None or other[0] == 0):
                none_from = m if none_from is None else none_from
                continue
            none_from = None
            cells.append(f"{m:g} N·s {h} of {n}" + (f" ({other[0]} without stepping)" if other else ""))
        text = "Pushed walks held, over every direction and gait phase: " + "; ".join(cells)
        if none_from is not None:
            text += ("; " if cells else "") + f"none at {none_from:g} N·s" + (" or more" if none_from < st[-1][0] else "")
        out.append(text + ".")
    base = baseline_totals(doc)
    if base:
        (ha, na), (hu, nu) = base["assisted"], base["unassisted"]
        text = (f"Unpushed, the walks held {ha} of {na} impact times with the root assistance and {hu} of {nu} "
                "without it")
        if na and nu and hu / nu < 0.5 <= ha / na:
            text += (": the walking ragdoll does not walk on its own. A pushed walk, whose assistance lets go "
                     "while the push carries it off the clip, is limited by the walker, not by the step")
        out.append(text + ".")
    return out


def pushes_figure(doc, out_dir):
    """Two panels: standing (share held against magnitude per direction, stepping solid, without dashed)
    and walking (pooled over directions and phases, with the unpushed walks' shares as horizontal lines)."""
    stand, walk, base = standing_series(doc), walking_series(doc), baseline_totals(doc)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10.0, 3.8), sharey=True)
    series = {"standing": {}, "walking": {}, "baseline": {}}
    for i, (d, modes) in enumerate(sorted(stand.items())):
        color = PALETTE[i % len(PALETTE)]
        for mode, label, style in MODES:
            pts = modes.get(mode, [])
            if not pts:
                continue
            xs, ys = [m for m, _, _ in pts], [h / n for _, h, n in pts]
            a.plot(xs, ys, style, marker="o", ms=3, color=color, label=f"{d}, {label}")
            series["standing"][f"{d} {label}"] = {"magnitude_ns": xs, "held_share": ys}
    a.set_title("Standing: chest pushes held")
    a.set_xlabel("push (N·s)")
    a.set_ylabel("share of starts held")
    a.set_ylim(-0.03, 1.03)
    if stand:
        a.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    for mode, label, style in MODES:
        pts = walk.get(mode, [])
        if not pts:
            continue
        xs, ys = [m for m, _, _ in pts], [h / n for _, h, n in pts]
        b.plot(xs, ys, style, marker="o", ms=3, color=PALETTE[0], label=label)
        series["walking"][label] = {"magnitude_ns": xs, "held_share": ys}
    if base:
        for key, color, text in (("assisted", PALETTE[2], "unpushed, assisted"),
                                 ("unassisted", PALETTE[3], "unpushed, no assistance")):
            h, n = base[key]
            if n:
                b.axhline(h / n, color=color, lw=1, ls=":", label=text)
                series["baseline"][key] = h / n
    b.set_title("Walking: chest pushes held (all directions and phases)")
    b.set_xlabel("push (N·s)")
    if walk or base:
        b.legend(loc="upper right")
    name = save(fig, out_dir, "pushes.png")
    return {"id": "pushes", "file": name, "kind": "pushes", "title": "Pushes: what balance and stepping hold",
            "caption": "Share of runs that kept their balance for the simulated seconds after a chest push "
                       "(no hand-off: balance alone decides), with capture-point stepping (solid) and without "
                       "(dashed). Right: the walk clips pushed at impact times over a gait cycle; dotted lines, "
                       "the same walks unpushed with and without the root assistance.",
            "series": series}


def provenance(doc, path):
    """One line: the file, the run's settings, the database and its features' checksum, and the build."""
    st = _settings(doc)
    parts = [f"From {path}"]
    run = []
    if st.get("seed") is not None:
        run.append(f"perturbation seed {st['seed']}")
    if st.get("starts") is not None:
        run.append(f"{st['starts']} starts per standing push")
    if st.get("seconds") is not None:
        run.append(f"{st['seconds']:g} s simulated after each push")
    if st.get("external_budget") is not None:
        run.append(f"external forces capped at {st['external_budget']:g} × body weight")
    if run:
        parts.append(", ".join(run))
    ds = doc.get("dataset") if isinstance(doc.get("dataset"), dict) else None
    if ds:
        sha = str(ds.get("features_sha256") or "")
        parts.append(f"database {ds.get('name', '?')} ({ds.get('n_base', '?')} rows"
                     + (f", features sha256 {sha[:12]}…" if sha else "") + ")")
    elif isinstance(doc.get("database"), str):
        parts.append(f"database {doc['database']} (no checksum recorded)")
    env = doc.get("environment") if isinstance(doc.get("environment"), dict) else {}
    if env.get("git_commit"):
        parts.append(f"built from commit {str(env['git_commit'])[:12]}" + (" with local changes" if env.get("git_dirty") else "")
                     + (f", {env['compiler']}" if env.get("compiler") else "")
                     + (f", {env['build_type']}" if env.get("build_type") else "")
                     + (f", on {env['cpu_model']}" if env.get("cpu_model") else ""))
    return "; ".join(parts) + "."


def limits_table(doc):
    """Standing limits per direction and mode."""
    rows = [[d, _limit_text(lim.get("stepping")), _limit_text(lim.get("no_stepping"))]
            for d, lim in doc.get("standing_limits", {}).items() if isinstance(lim, dict)]
    rule = f"held in {_rule(doc)} perturbed starts" if _rule(doc) else "held"
    return table("Standing pushes: the largest magnitude held", ["direction", "stepping", "no stepping"], rows,
                 f"The largest chest push up to which every magnitude {rule}.")


def walking_table(doc):
    """Pushed walks held per magnitude and gait phase (pooled over directions), stepping / no stepping."""
    cells, phases = _walking_cells(doc)
    mags = {m for m, ph in cells if ph is not None}
    rows = []
    for m in sorted(mags):
        row = [f"{m:g}"]
        for ph in phases:
            c = cells.get((m, ph))
            if not c or not c["stepping"][1]:
                row.append("—")
                continue
            (hs, ns), (hn, nn) = c["stepping"], c["no_stepping"]
            row.append(f"{hs}/{ns}" + (f" · {hn}/{nn}" if nn else ""))
        rows.append(row)
    return table("Pushed walks held, by gait phase at the impact", ["push (N·s)"] + phases, rows,
                 "Runs held with stepping · without stepping, over every push direction and both walk clips.")


def baseline_table(doc):
    """The unpushed walks per clip: held with the root assistance and without it; None without rows."""
    rows = []
    for b in doc.get("walking_baseline", []):
        (ha, na), (hu, nu) = _held(b.get("assisted")), _held(b.get("unassisted"))
        rows.append([str(b.get("clip", "?")).rsplit("/", 1)[-1], f"{ha}/{na}" if na else "—", f"{hu}/{nu}" if nu else "—"])
    if not rows:
        return None
    return table("Unpushed walks held", ["clip", "with the root assistance", "without it"], rows,
                 "The pushed walks' impact times without a push (stepping on), for the simulated seconds: what a "
                 "pushed walk is measured against. The assistance is the capped root spring toward the clip "
                 "(TransitionConfig::assist), which lets go while a push carries the body off the clip.")
