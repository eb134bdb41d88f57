"""Transition quality against search latency, its spread across scenarios, the deltas against brute
force with their bootstrap intervals, and the rank ladder.

Input: RESULTS/transitions/summary.json, schema_version 2 (docs/transitions.md): "methods" is an object
{spec: {"exact", "build_s", "kinds": {kind | "all": {success_rate, fell_rate, rest_detected_rate,
<score>_mean, search_latency_us_mean, delta_vs_brute: {<score>: {mean, ci95_lo, ci95_hi, wins, losses,
ties}}}}}}, and "scores" the score table (load.transition_scores). load.method_list() flattens "methods"
to the per-method rows the figures and tables read (the "all" entry, with "method", "latency_us_mean" and
"by_kind"); a schema-1 list of rows passes through.
"""

from __future__ import annotations

import json
import math
import re
from collections import Counter

import numpy as np

from .load import _number, method_list, score_label, transition_scores  # noqa: F401 (method_list: re-exported)
from .plotting import Styles, clean, plt, save

SUMMARY_PANELS = (("success_rate", "success rate"), ("settle_residual_cm_mean", "settle residual (cm)"),
                  ("blend_jump_cm_mean", "jump into mocap (cm)"),
                  ("foot_skate_cm_mean", "foot skate during blend (cm)"))
SCENARIO_PANELS = (("latency_us", "search latency (µs, log)"), ("settle_residual_cm", "settle residual (cm)"),
                   ("blend_jump_cm", "jump into mocap (cm)"), ("jerk_ratio", "blend jerk ÷ clip's"),
                   ("foot_skate_cm", "foot skate (cm)"), ("time_to_mocap_s", "impact → back on mocap (s)"))
VIEWER_PANELS = (("root_velocity_jump_mps", "root velocity jump at the hand-back (m/s)"),
                 ("float_s", "floating (s)"), ("hold_s", "standing still while the clip moves (s)"))
RANK_RE = re.compile(r"^rank\(r=(\d+)\)$")


def method_order(summary):
    """Method names ordered by mean search latency (unknown latency last)."""
    ms = method_list(summary)
    return [m["method"] for m in sorted(ms, key=lambda m: (_lat_key(m), str(m["method"])))]


def _lat_key(m):
    v = _number(m.get("latency_us_mean"))
    return v if math.isfinite(v) else math.inf


def quality_vs_latency(summary, out_dir, styles: Styles):
    methods = method_list(summary)
    fig, axes = plt.subplots(1, 4, layout='constrained', figsize=(15, 3.8))
    series = {}
    for ax, (field, ylabel) in zip(axes, SUMMARY_PANELS):
        xs, ys, names = [], [], []
        for m in methods:
            x, y = _number(m.get("latency_us_mean")), _number(m.get(field))
            name = str(m["method"])
            xs.append(x), ys.append(y), names.append(name)
            if math.isfinite(x) and math.isfinite(y):
                ax.scatter([x], [y], color=styles.color(name), marker=styles.marker(name), s=30, zorder=3)
                ax.annotate(name, (x, y), textcoords="offset points", xytext=(4, 3), fontsize=6)
        ax.set_xscale("log")
        ax.set_xlabel("search latency, mean (µs, log)")
        ax.set_ylabel(ylabel)
        if field == "success_rate":
            ax.set_ylim(-0.02, 1.05)
        series[field] = {"methods": names, "latency_us": clean(xs), "value": clean(ys)}
    fig.suptitle("Transition quality against search latency (one point per method)")
    name = save(fig, out_dir, "transitions_vs_latency.png")
    return {"id": "transitions:vs-latency", "file": name, "kind": "transitions",
            "title": "Transition quality vs search latency",
            "caption": ("Per-method means over all scenarios. Lower residual, discontinuity and skate are "
                        "better; a fast method that lowers the success rate is not a free win."),
            "series": series}


def distributions(summary, out_dir):
    order = method_order(summary)
    scen = summary.get("scenarios") or []
    # The fixed panels, then the viewer scores where the summary's records have them (truth issue).
    panels = list(SCENARIO_PANELS) + [(f, lab) for f, lab in VIEWER_PANELS if any(f in sc for sc in scen)]
    rows = 1 if len(panels) <= 6 else 2
    cols = math.ceil(len(panels) / rows)
    fig, axes = plt.subplots(rows, cols, layout='constrained',
                             figsize=(16, rows * max(3.5, 0.3 * len(order) + 1.5)), sharey=True, squeeze=False)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    axes = list(axes.flat)
    series = {}
    for ax, (field, xlabel) in zip(axes, panels):
        data = {m: [v for v in (_number(s.get(field)) for s in scen if s.get("method") == m)
                    if math.isfinite(v)] for m in order}
        shown = [m for m in order if data[m]]
        if shown:
            ax.boxplot([data[m] for m in shown], positions=[order.index(m) for m in shown], orientation="horizontal",
                       widths=0.6, showfliers=True, flierprops={"markersize": 2})
        for m in order:
            if not data[m]:    # say so rather than leave a silent gap
                ax.text(0.02, order.index(m), "no values", transform=ax.get_yaxis_transform(), va="center",
                        fontsize=7, color="#888888", style="italic")
        ax.set_yticks(range(len(order)), order)
        ax.set_xlabel(xlabel)
        if field == "latency_us":
            ax.set_xscale("log")
        series[field] = {m: data[m] for m in order}
    axes[0].invert_yaxis()  # shared y: every panel follows
    fig.suptitle(f"Distributions across scenarios ({len(scen)} scenario records; failed scenarios keep "
                 "whatever they measured)")
    name = save(fig, out_dir, "transitions_distributions.png")
    return {"id": "transitions:distributions", "file": name, "kind": "transitions-distributions",
            "title": "Transition scores across scenarios",
            "caption": ("Box plots per method (box = quartiles, whiskers = 1.5 IQR, dots = outliers), methods "
                        "ordered by mean search latency."),
            "series": series}


def reason_kind(reason: str) -> str:
    """A failure reason without its particulars, so equal causes count together:
    'exploding: joint left_elbow separated by 0.11 m ...' -> 'exploding';
    'settle residual 17.6 cm over 10 cm' -> 'settle residual # cm over # cm'."""
    text = str(reason or "unknown").strip()
    if ":" in text:
        text = text.split(":", 1)[0]
    return re.sub(r"\s+", " ", re.sub(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", text)).strip() or "unknown"


def failure_counts(summary):
    """{method: {reason kind: count}} over scenarios with success false (see reason_kind)."""
    out = {m: {} for m in method_order(summary)}
    for s in summary.get("scenarios") or []:
        if s.get("success") is False:
            reason = reason_kind(s.get("failure_reason"))
            d = out.setdefault(s["method"], {})
            d[reason] = d.get(reason, 0) + 1
    return out


def _delta(m, score):
    d = ((m.get("delta_vs_brute") or {}).get(score)) or {}
    return _number(d.get("mean")), _number(d.get("ci95_lo")), _number(d.get("ci95_hi"))


def deltas_vs_brute(summary, out_dir):
    """Forest plot: per score, each method's mean Δ against brute with its paired bootstrap 95% interval.
    None when the summary has no deltas (schema 1)."""
    methods = [m for m in method_list(summary) if m.get("delta_vs_brute")]
    if not methods:
        return None
    order = [m for m in method_order(summary) if any(x["method"] == m for x in methods)]
    by = {m["method"]: m for m in methods}
    scores = transition_scores(summary)
    rows = max(1, math.ceil(len(scores) / 4))
    fig, axes = plt.subplots(rows, 4, layout='constrained', figsize=(16, max(2.5 * rows, 0.25 * rows * len(order) + 3)),
                             sharey=True, squeeze=False)
    for ax in list(axes.flat)[len(scores):]:
        ax.set_visible(False)
    series = {}
    for ax, sc in zip(axes.flat, scores):
        score, label = sc["name"], score_label(sc)
        vals = {}
        for i, name in enumerate(order):
            mean, lo, hi = _delta(by[name], score)
            vals[name] = {"mean": clean([mean])[0], "ci95_lo": clean([lo])[0], "ci95_hi": clean([hi])[0]}
            if math.isfinite(mean):
                excl = math.isfinite(lo) and math.isfinite(hi) and (lo > 0 or hi < 0)
                ax.errorbar([mean], [i], xerr=[[mean - lo if math.isfinite(lo) else 0],
                                              [hi - mean if math.isfinite(hi) else 0]],
                            fmt="o", ms=4, color="#c0392b" if excl else "#34495e", capsize=3)
            else:
                ax.text(0.02, i, "no values", transform=ax.get_yaxis_transform(), va="center", fontsize=7,
                        color="#888888", style="italic")
        ax.axvline(0, color="#888888", lw=0.8)
        ax.set_yticks(range(len(order)), order)
        ax.set_xlabel(f"Δ {label} vs brute")
        series[score] = vals
    axes[0][0].invert_yaxis()
    fig.suptitle("Paired differences against brute force on the same hand-off (mean, bootstrap 95% interval; "
                 "red: the interval excludes 0)")
    name = save(fig, out_dir, "transitions_deltas.png")
    return {"id": "transitions:deltas", "file": name, "kind": "transitions-deltas",
            "title": "Transition scores: Δ against brute with 95% intervals",
            "caption": ("Every method searches from brute's hand-off state; Δ = method − brute per scenario. "
                        + direction_note(scores) + " Intervals: paired bootstrap, 10,000 resamples, fixed seed."),
            "series": series}


def direction_note(scores):
    """Which way each score is better, in words, for captions."""
    higher = [s["label"] for s in scores if s.get("better") == "higher"]
    if not higher:
        return "All scores are lower-is-better (Δ > 0: worse than brute)."
    return ("Lower is better (Δ > 0: worse than brute) except for " + ", ".join(higher) +
            ", where higher is better.")


def rank_ladder(summary, out_dir):
    """Δ vs brute of the rank(r=R) ladder against R (log), for the jump, the time back and the residual,
    plus the success rate. None without rank methods."""
    rungs = []
    for m in method_list(summary):
        hit = RANK_RE.match(str(m["method"]))
        if hit:
            rungs.append((int(hit.group(1)), m))
    if not rungs:
        return None
    rungs.sort(key=lambda x: x[0])
    rs = [r for r, _ in rungs]
    panels = (("blend_jump_cm", "Δ jump into mocap (cm)"), ("time_to_mocap_s", "Δ time to mocap (s)"),
              ("settle_residual_cm", "Δ settle residual (cm)"))
    fig, axes = plt.subplots(1, 4, layout='constrained', figsize=(16, 3.8))
    series = {"r": rs}
    for ax, (score, label) in zip(axes, panels):
        means, los, his = zip(*(_delta(m, score) for _, m in rungs))
        pts = [(r, mu, lo, hi) for r, mu, lo, hi in zip(rs, means, los, his) if math.isfinite(mu)]
        if pts:
            ax.errorbar([p[0] for p in pts], [p[1] for p in pts],
                        yerr=[[p[1] - p[2] if math.isfinite(p[2]) else 0 for p in pts],
                              [p[3] - p[1] if math.isfinite(p[3]) else 0 for p in pts]], fmt="o-", ms=4, capsize=3)
            ax.set_xscale("log")
        else:
            ax.text(0.5, 0.5, "no values", transform=ax.transAxes, ha="center", color="#888888", style="italic")
        ax.axhline(0, color="#888888", lw=0.8)
        ax.set_xlabel("r (brute's r-th distinct neighbour, log)")
        ax.set_ylabel(label)
        series[score] = {"mean": clean(means), "ci95_lo": clean(los), "ci95_hi": clean(his)}
    succ = [_number(m.get("success_rate")) for _, m in rungs]
    axes[3].plot(rs, succ, "o-", ms=4)
    axes[3].set_xscale("log")
    axes[3].set_ylim(-0.02, 1.05)
    axes[3].set_xlabel("r (log)")
    axes[3].set_ylabel("success rate")
    series["success_rate"] = clean(succ)
    fig.suptitle("The rank ladder: what a worse match costs (Δ against brute, bootstrap 95% intervals)")
    name = save(fig, out_dir, "transitions_rank_ladder.png")
    return {"id": "transitions:rank-ladder", "file": name, "kind": "transitions-ladder",
            "title": "Rank ladder", "series": series,
            "caption": ("rank(r=R) answers brute's R-th distinct neighbour (frames of one clip < 0.5 s apart count "
                        "once) and goes through the same pipeline from the same hand-off.")}


def keyframe_sweep(docs, out_dir):
    """Transition quality against the database's keyframe threshold τ (config.keyframe_tau, 0 = every frame),
    one line per method present, from several transitions summaries (make transitions-full). None unless at
    least two distinct τ values are given."""
    pts = []
    for d in docs or []:
        tau = _number((d.get("config") or {}).get("keyframe_tau"))
        pts.append((0.0 if not math.isfinite(tau) else tau, _number((d.get("dataset") or {}).get("rows_searched")),
                    {m["method"]: m for m in method_list(d)}))
    if len({p[0] for p in pts}) < 2:
        return None
    pts.sort(key=lambda p: p[0])
    taus = [p[0] for p in pts]
    # Methods run at two or more τ values (a one-point series says nothing about τ).
    methods = [m for m in dict.fromkeys(m for p in pts for m in p[2]) if sum(m in p[2] for p in pts) >= 2]
    panels = (("success_rate", "success rate"), ("settle_residual_cm_mean", "settle residual (cm)"),
              ("blend_jump_cm_mean", "jump into mocap (cm)"), ("time_to_mocap_s_mean", "time to mocap (s)"))
    fig, axes = plt.subplots(1, 4, layout='constrained', figsize=(16, 3.8))
    series = {"tau": taus, "rows": clean([p[1] for p in pts])}
    for ax, (field, label) in zip(axes, panels):
        series[field] = {}
        for m in methods:
            ys = [_number(p[2].get(m, {}).get(field)) for p in pts]
            series[field][m] = clean(ys)
            if any(math.isfinite(y) for y in ys):
                ax.plot(taus, ys, "o-", ms=4, label=m)
        ax.set_xlabel("keyframe threshold τ (feature m; 0 = every frame)")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    fig.suptitle("How far the database can shrink before transitions suffer (rows searched: " +
                 ", ".join(f"τ={t:g}: {int(r) if math.isfinite(r) else '?'}" for t, r in zip(taus, [p[1] for p in pts])) + ")")
    name = save(fig, out_dir, "transitions_keyframes.png")
    return {"id": "transitions:keyframes", "file": name, "kind": "transitions-keyframes",
            "title": "Transition quality vs keyframe threshold τ", "series": series,
            "caption": ("Each point is a whole transitions run on a database reduced at τ (the seed's data "
                        "reduction); the rank(r=R) rungs are relative to that run's own brute.")}


def seed_groups(docs):
    """The transitions summaries that differ only in their seed, as one list per shared configuration
    (everything in "config" but "seed"), each sorted by seed; only groups of three or more seeds."""
    groups = {}
    for d in docs or []:
        cfg = dict((d or {}).get("config") or {})
        seed = cfg.pop("seed", None)
        if seed is None or not method_list(d):
            continue
        groups.setdefault(json.dumps(cfg, sort_keys=True, default=str), {})[seed] = d
    return [[g[s] for s in sorted(g)] for g in groups.values() if len(g) >= 3]


def seed_stability_stats(docs):
    """Across summaries that differ only in their seed: per method its success rate per seed, its rank per
    seed (by success rate, equal rates sharing a rank), its tier against brute per seed (the paired 95%
    interval on the failure-rate gap: 'worse' above 0, 'better' below, else 'tied'), and how many seeds
    agree with the most common ranking and tier. None unless three or more seeds share a configuration
    (the largest such group is used)."""
    groups = seed_groups(docs)
    if not groups:
        return None
    runs = max(groups, key=len)
    seeds = [r["config"]["seed"] for r in runs]
    # brute first (the reference), then by search latency.
    order = sorted(method_order(runs[0]), key=lambda m: m != "brute")
    rows = [{x["method"]: x for x in method_list(r)} for r in runs]
    methods = [m for m in order if all(m in by for by in rows)]
    success = {m: [] for m in methods}
    ranks, tiers, gaps = [], {m: [] for m in methods}, {m: [] for m in methods}
    for by in rows:
        rates = {m: _number(by[m].get("success_rate")) for m in methods}
        for m in methods:
            success[m].append(rates[m])
        distinct = sorted({v for v in rates.values() if math.isfinite(v)}, reverse=True)
        ranks.append(tuple(distinct.index(rates[m]) + 1 if math.isfinite(rates[m]) else None for m in methods))
        for m in methods:
            mean, lo, hi = _delta(by[m], "failed")
            gaps[m].append((mean, lo, hi))
            tiers[m].append("worse" if lo > 0 else "better" if hi < 0 else "tied" if math.isfinite(mean) else None)
    modal_n = Counter(ranks).most_common(1)[0][1]
    pooled, n_distinct = _pooled_failure_gaps(runs, methods)
    per = {}
    for i, m in enumerate(methods):
        rank_c = Counter(rk[i] for rk in ranks).most_common(1)[0]
        tier_c = Counter(tiers[m]).most_common(1)[0]
        per[m] = {"success": success[m], "ranks": [rk[i] for rk in ranks], "modal_rank": rank_c[0],
                  "modal_rank_seeds": rank_c[1], "tiers": tiers[m], "modal_tier": tier_c[0],
                  "modal_tier_seeds": tier_c[1], "failed_gap": gaps[m], "pooled_failed_gap": pooled.get(m)}
    return {"seeds": seeds, "methods": methods, "per_method": per, "pooled_scenarios": n_distinct,
            "modal_ranking_seeds": modal_n, "docking": bool(runs[0]["config"].get("docking")),
            "scenarios": runs[0]["config"].get("scenarios")}


def _pooled_failure_gaps(runs, methods, resamples=10_000, seed=12):
    """Every method's failure-rate gap to brute pooled over the seeds' scenarios, each distinct scenario once
    (seeds draw from one finite grid, so the same scenario recurs, and its outcome is deterministic; its id
    without the leading draw number names it): (mean, ci95_lo, ci95_hi) from a paired percentile bootstrap
    (numpy default_rng(seed)), and the number of distinct scenarios paired. {} without brute records."""
    failed = {}
    for r in runs:
        for sc in r.get("scenarios") or []:
            key = str(sc.get("scenario_id", "")).split("_", 1)[-1]
            failed.setdefault(key, {})[sc.get("method")] = 0.0 if sc.get("success") else 1.0
    keys = sorted(k for k, v in failed.items() if "brute" in v)
    if not keys:
        return {}, 0
    out = {}
    for m in methods:
        d = np.array([failed[k][m] - failed[k]["brute"] for k in keys if m in failed[k]])
        if not len(d):
            continue
        rng = np.random.default_rng(seed)  # the same resamples for every method with the same pairs
        means = np.concatenate([d[rng.integers(0, len(d), size=(min(1000, resamples - i), len(d)))].mean(axis=1)
                                for i in range(0, resamples, 1000)])
        out[m] = (float(d.mean()), float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5)))
    return out, len(keys)


def seed_stability(docs, out_dir):
    """Success rate per seed for every method, and each method's failure-rate gap to brute with its paired
    interval per seed: whether a ranking of methods survives a new draw of scenarios. None unless three
    or more seeds share a configuration (make transitions-seeds)."""
    st = seed_stability_stats(docs)
    if st is None:
        return None
    seeds, methods, per = st["seeds"], st["methods"], st["per_method"]
    fig, (a, b) = plt.subplots(1, 2, layout='constrained', figsize=(15, 4.2))
    for i, m in enumerate(methods):
        a.plot(range(len(seeds)), [100 * v for v in per[m]["success"]], "o-", ms=4, lw=1,
               label=m, alpha=0.85, zorder=3 - 0.1 * i)
        off = (i - (len(methods) - 1) / 2) * 0.8 / max(1, len(methods))
        for k, (mean, lo, hi) in enumerate(per[m]["failed_gap"]):
            if not math.isfinite(mean):
                continue
            excl = lo > 0 or hi < 0
            b.errorbar([k + off], [100 * mean], yerr=[[100 * (mean - lo)], [100 * (hi - mean)]], fmt="o", ms=3,
                       capsize=2, color=f"C{i}", mec="#c0392b" if excl else f"C{i}", mew=1.5 if excl else 0.5,
                       label=m if k == 0 else None)
    for ax in (a, b):
        ax.set_xticks(range(len(seeds)), [str(s) for s in seeds])
        ax.set_xlabel("scenario seed")
    a.set_ylabel("success rate (%)")
    b.set_ylabel("failure-rate gap to brute (points, 95% interval)")
    b.axhline(0, color="#888888", lw=0.8)
    a.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=min(5, len(methods)))
    b.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=min(5, len(methods)))
    fig.suptitle(f"Method ranking across {len(seeds)} scenario seeds ({st['scenarios']} scenarios each"
                 f"{', docking' if st['docking'] else ''}): the full ranking by success rate is the most common "
                 f"one in {st['modal_ranking_seeds']} of {len(seeds)}")
    name = save(fig, out_dir, "transitions_seeds.png")
    series = {"seeds": seeds, "success_rate": {m: clean(per[m]["success"]) for m in methods},
              "failed_gap": {m: [clean(list(g)) for g in per[m]["failed_gap"]] for m in methods}}
    return {"id": "transitions:seeds", "file": name, "kind": "transitions-seeds",
            "title": "Transition ranking across scenario seeds", "series": series, "stats": st,
            "caption": (f"Each seed draws another {st['scenarios']} scenarios from the same kinds; everything "
                        "else is the same. Right: the paired gap in failure rate to brute per seed (a red edge: "
                        "the interval excludes 0). A ranking whose order changes from seed to seed, with intervals that hold "
                        "0, is within the scenarios' luck.")}


def budget_groups(docs):
    """The transitions summaries that differ only in their external-force budget (and docking), as
    {docking: {budget: summary}}; only when two or more budgets were run (make transitions-budget)."""
    groups = {}
    for d in docs or []:
        cfg = dict((d or {}).get("config") or {})
        budget = cfg.pop("external_budget", None)
        cfg.pop("assist_max_n", None)  # follows from the budget
        docking = bool(cfg.pop("docking", False))
        cfg.pop("handoff_dist", None)  # differs with docking
        if budget is None or not method_list(d):
            continue
        groups.setdefault(json.dumps(cfg, sort_keys=True, default=str), {}).setdefault(docking, {})[budget] = d
    best = max(groups.values(), key=lambda g: sum(len(v) for v in g.values()), default=None)
    if not best or max(len(v) for v in best.values()) < 2:
        return None
    return best


def budget_curve(docs, out_dir):
    """Success rate, fell rate and the external figures against the external-force budget B (× body
    weight), one line per method and docking setting: what each level of faked help buys. None unless
    two or more budgets share a configuration."""
    groups = budget_groups(docs)
    if groups is None:
        return None
    panels = (("success_rate", "success rate (%)", 100.0), ("fell_rate", "fell rate (%)", 100.0),
              ("external_peak_bw_max", "external force, peak (× body weight)", 1.0),
              ("external_oppose_ratio_mean", "external impulse against the hit ÷ hit, mean", 1.0))
    fig, axes = plt.subplots(1, len(panels), layout='constrained', figsize=(16, 3.8))
    series = {}
    for docking in sorted(groups):
        runs = groups[docking]
        budgets = sorted(runs)
        methods = [m["method"] for m in method_list(runs[budgets[0]])]
        for name in methods:
            label = f"{name}, docking {'on' if docking else 'off'}"
            rows = [{x["method"]: x for x in method_list(runs[b])}.get(name, {}) for b in budgets]
            series[label] = {"budget": budgets}
            for ax, (field, ylabel, scale) in zip(axes, panels):
                ys = [scale * _number(r.get(field)) for r in rows]
                series[label][field] = clean(ys)
                ax.plot(budgets, ys, "o-" if docking else "s--", ms=4, lw=1, label=label)
                ax.set_xlabel("external budget B (× body weight)")
                ax.set_ylabel(ylabel)
    axes[0].legend(fontsize=7)
    name = save(fig, out_dir, "transitions_budget.png")
    n = next(iter(next(iter(groups.values())).values()))["config"].get("scenarios")
    return {"id": "transitions:budget", "file": name, "kind": "transitions-budget",
            "title": "What the external-force budget buys",
            "caption": (f"Each point is one transitions run ({n} scenarios) at budget B: the cap on the sum over "
                        "links of every external force (root assistance, docking) in a step, as a multiple of "
                        "body weight. Success bought by a larger B is the springs' doing, not the character's."),
            "series": series}


def _lying_nearest(doc):
    """The median exact nearest-frame distance of the hand-off poses of scenarios that fell (brute's records:
    the pose the database must hold for a fallen body), and how many there were."""
    ds = sorted(_number(sc.get("handoff_exact_dist")) for sc in (doc.get("scenarios") or [])
                if sc.get("method") == "brute" and sc.get("fell"))
    ds = [d for d in ds if math.isfinite(d)]
    return (float(np.median(ds)) if ds else float("nan")), len(ds)


def database_groups(docs):
    """The transitions summaries that differ only in their database (dataset name) and velocity re-rank
    (config.rerank_velocity), as a list of {"label", "dataset", "rows", "rerank", "doc"}: the smallest database
    first, re-ranked variants after their plain run. Latencies and the frames they cost are measured per run
    and so differ with the database; they do not split a group. None unless two or more variants share a
    configuration (make transitions-ragdoll)."""
    groups = {}
    for d in docs or []:
        cfg = dict((d or {}).get("config") or {})
        if not method_list(d):
            continue
        rerank = _number(cfg.pop("rerank_velocity", 0.0))
        rerank = 0.0 if not math.isfinite(rerank) else rerank
        for k in ("latency_us", "delay_frames"):
            cfg.pop(k, None)
        ds = (d.get("dataset") or {})
        name = str(ds.get("name", "?"))
        groups.setdefault(json.dumps(cfg, sort_keys=True, default=str), {})[(name, rerank)] = d
    best = max(groups.values(), key=len, default=None)
    if not best or len(best) < 2:
        return None
    out = []
    for (name, rerank), d in best.items():
        rows = _number((d.get("dataset") or {}).get("rows_searched"))
        label = name + (f", re-rank W={rerank:g} s" if rerank > 0 else "")
        out.append({"label": label, "dataset": name, "rows": rows, "rerank": rerank, "doc": d})
    out.sort(key=lambda v: (v["rows"] if math.isfinite(v["rows"]) else math.inf, v["rerank"]))
    return out


def _variant_methods(variants):
    """Every variant's methods, in the first variant's order by search latency, the others' after them."""
    return list(dict.fromkeys(m for v in variants for m in method_order(v["doc"])))


def database_comparison(docs, out_dir):
    """Success rate and search latency per method on each database (and velocity re-rank) of one configuration,
    and the fallen bodies' nearest-frame distance: what a bigger database does to the transitions. None unless
    database_groups finds two or more variants."""
    variants = database_groups(docs)
    if variants is None:
        return None
    methods = _variant_methods(variants)
    fig, axes = plt.subplots(1, 3, layout='constrained', figsize=(16, 4.2))
    width = 0.8 / len(variants)
    series = {"variants": [v["label"] for v in variants], "rows": clean([v["rows"] for v in variants]),
              "success_rate": {}, "latency_us": {}, "lying_nearest_median": []}
    for i, v in enumerate(variants):
        rows = {m["method"]: m for m in method_list(v["doc"])}
        succ = [100 * _number(rows.get(m, {}).get("success_rate")) for m in methods]
        lat = [_number(rows.get(m, {}).get("latency_us_mean")) for m in methods]
        series["success_rate"][v["label"]] = clean(succ)
        series["latency_us"][v["label"]] = clean(lat)
        xs = [k + (i - (len(variants) - 1) / 2) * width for k in range(len(methods))]
        rows_txt = f"{int(v['rows']):,} rows" if math.isfinite(v["rows"]) else "? rows"
        axes[0].bar(xs, succ, width, label=f"{v['label']} ({rows_txt})", color=f"C{i}")
        axes[1].bar(xs, lat, width, color=f"C{i}")
        med, n = _lying_nearest(v["doc"])
        series["lying_nearest_median"].append(med if math.isfinite(med) else None)
        axes[2].bar([i], [med], 0.6, color=f"C{i}")
        axes[2].text(i, med if math.isfinite(med) else 0, f"n={n}", ha="center", va="bottom", fontsize=7)
    for ax in axes[:2]:
        ax.set_xticks(range(len(methods)), methods, rotation=20, fontsize=8)
    axes[0].set_ylabel("success rate (%)")
    axes[1].set_ylabel("search latency (µs, log)")
    axes[1].set_yscale("log")
    axes[2].set_xticks(range(len(variants)), [v["label"] for v in variants], rotation=20, fontsize=8)
    axes[2].set_ylabel("fallen hand-off pose → nearest frame\n(median, feature units)")
    axes[0].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=1)
    name = save(fig, out_dir, "transitions_databases.png")
    n = variants[0]["doc"].get("config", {}).get("scenarios")
    return {"id": "transitions:databases", "file": name, "kind": "transitions-databases",
            "title": "Transitions over a bigger database", "series": series, "variants": variants,
            "caption": (f"The same {n} scenarios on each database, every method deciding its own hand-off with its "
                        "measured latency charged in frames. The ragdoll databases add the CMU and Bandai clips "
                        "retargeted onto the character (docs/transitions.md). Right: how far a fallen body's pose is "
                        "from the nearest frame the database holds, over the scenarios that fell.")}


def _paired(a, b, method):
    """Scenarios where `method` succeeded in run b and not in a (wins), and the reverse (losses), by scenario id."""
    ra = {x.get("scenario_id"): bool(x.get("success")) for x in a.get("scenarios") or [] if x.get("method") == method}
    rb = {x.get("scenario_id"): bool(x.get("success")) for x in b.get("scenarios") or [] if x.get("method") == method}
    both = ra.keys() & rb.keys()
    return sum(rb[k] and not ra[k] for k in both), sum(ra[k] and not rb[k] for k in both)


def database_sentences(variants):
    """What the bigger database does, in words: per variant after the first, the most successful method there
    and brute's cost (its latency and the frames it is charged); for a re-ranked variant, the change per method
    against the same database without it, paired per scenario. `variants` as database_groups returns them."""
    out = []
    first = variants[0]
    plain = {v["dataset"]: v for v in variants if not v["rerank"]}
    for v in variants[1:]:
        rows = {m["method"]: m for m in method_list(v["doc"])}
        base = {m["method"]: m for m in method_list(first["doc"])}
        succ = {m: _number(r.get("success_rate")) for m, r in rows.items()}
        if not succ:
            continue
        if v["rerank"] > 0 and v["dataset"] in plain:
            ref = plain[v["dataset"]]
            ref_rows = {m["method"]: m for m in method_list(ref["doc"])}
            parts = []
            for m in method_order(v["doc"]):
                a, b = _number(ref_rows.get(m, {}).get("success_rate")), succ.get(m, math.nan)
                if math.isfinite(a) and math.isfinite(b):
                    w, l = _paired(ref["doc"], v["doc"], m)
                    parts.append(f"{m} {100 * (b - a):+.1f} points ({w} won, {l} lost)")
            out.append(f"Re-ranking the 16 nearest frames by root velocity (W = {v['rerank']:g} s) on {v['dataset']}: "
                       + "; ".join(parts) + ", paired per scenario.")
            continue
        rows_txt = f"{int(v['rows']):,} rows" if math.isfinite(v["rows"]) else "its rows"
        parts = []
        for m in method_order(v["doc"]):
            if m == "brute" or not math.isfinite(succ.get(m, math.nan)):
                continue
            d = 100 * (succ[m] - _number(base.get(m, {}).get("success_rate")))
            lat = _number(rows[m].get("latency_us_mean"))
            parts.append(f"{m} {100 * succ[m]:.1f}% ({d:+.1f}" + (f", {lat:,.0f} µs" if math.isfinite(lat) else "") + ")")
        text = (f"On {v['label']} ({rows_txt}), against {first['label']}: " + "; ".join(parts) + ".")
        if "brute" in rows:
            lat = _number(rows["brute"].get("latency_us_mean"))
            delay = ((v["doc"].get("config") or {}).get("delay_frames") or {}).get("brute")
            b0 = _number(base.get("brute", {}).get("success_rate"))
            text += (f" Exact brute force takes {lat / 1000:.1f} ms a search there"
                     + (f", answers {delay} frames late" if delay is not None else "")
                     + f", and succeeds in {100 * succ['brute']:.1f}% ({100 * (succ['brute'] - b0):+.1f} points): "
                     "the search's speed now changes the transitions.")
        out.append(text)
    return out
