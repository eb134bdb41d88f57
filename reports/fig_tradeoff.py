"""The seed's trade-off, measured: per-joint (decoupled) and paired-joint group search against the exact
kd-tree, one figure per (dataset, query set, k).

Input: ok search records. Reference = the fastest `kdtree` setting whose recall@k is exact (1.0); if the
run has no exact kd-tree, the fastest exact `brute` run (named in the caption). Per decoupled/paired
setting: speed-up = reference latency_us_mean / its latency_us_mean; accuracy = recall@1, exact_nn_rate
(fraction of queries whose first answer is the true nearest frame) and mean distance ratio.
"""

from __future__ import annotations

import math

from . import metrics
from .plotting import clean, plt, save, slug

COMPOSITES = ("decoupled", "paired")


def is_composite(rec) -> bool:
    return str(rec.get("method", "")).startswith(COMPOSITES) and not metrics.is_peer(rec)


def parse_group_size(value) -> float:
    """Joints per group from a `groups` build parameter: "auto:G" -> G; explicit joint lists
    "0+5;1+7;2" -> mean group size (5 joints / 3 groups); a plain number -> itself; else NaN."""
    text = str(value).strip()
    if text.startswith("auto:"):
        text = text[5:]
    try:
        return float(text)
    except ValueError:
        pass
    groups = [g for g in text.split(";") if g.strip()]
    if groups and all(p.strip().isdigit() for g in groups for p in g.split("+")):
        return sum(len(g.split("+")) for g in groups) / len(groups)
    return math.nan


def group_size(rec) -> float:
    """Joints per group from a build parameter whose name mentions 'group' (paired: groups=auto:G);
    decoupled is 1 by definition (one joint per index); NaN when unknown."""
    if str(rec.get("method", "")).startswith("decoupled"):
        return 1.0
    for key, value in sorted((rec.get("build_params") or {}).items()):
        if "group" in key.lower():
            g = parse_group_size(value)
            if g == g:
                return g
    return math.nan


def reference(recs):
    """(record, description) of the exact reference, or (None, reason)."""
    for name in ("kdtree", "brute"):
        cands = [r for r in recs if r.get("method") == name and not metrics.is_peer(r)
                 and metrics.meets(r.get("recall_at_k"), 1.0) and metrics.finite(r.get("latency_us_mean"))]
        if cands:
            best = min(cands, key=lambda r: r["latency_us_mean"])
            return best, f"exact {name} ({metrics.setting_label(best)})"
    return None, "no exact kdtree or brute run"


def tradeoff_figures(records, out_dir):
    """Returns (figures, notes): FigureInfo dicts and 'not run' notes for groups that could not be drawn."""
    figs, notes = [], []
    plain = [r for r in records if not r.get("scale_of")]
    groups = metrics.group_by(plain, "dataset", "query_set", "k")
    for (dataset, query_set, k), recs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        comps = [r for r in recs if is_composite(r)]
        if not comps:
            continue
        ref, why = reference(recs)
        if ref is None:
            notes.append(f"trade-off for {dataset}/{query_set}: {why} to compare decoupled/paired against")
            continue
        figs.append(_one(dataset, query_set, k, ref, why, comps, out_dir))
    if not figs and not notes:
        notes.append("trade-off: no decoupled or paired runs in the results")
    return figs, notes


def _one(dataset, query_set, k, ref, ref_text, comps, out_dir):
    comps = sorted(comps, key=lambda r: (group_size(r) if group_size(r) == group_size(r) else 1e9,
                                         metrics.natural_key(metrics.setting_label(r))))
    rows = [ref] + comps
    labels = [metrics.setting_label(r) for r in rows]
    speedup = [ref["latency_us_mean"] / r["latency_us_mean"] if r["latency_us_mean"] > 0 else math.nan
               for r in rows]
    r1 = [r["recall_at_1"] for r in rows]
    exact = [r["exact_nn_rate"] for r in rows]
    ratio = [r["mean_dist_ratio"] for r in rows]
    y = list(range(len(rows)))
    h = max(2.5, 0.32 * len(rows) + 1.2)
    fig, (a1, a2, a3) = plt.subplots(1, 3, layout='constrained', figsize=(12, h), sharey=True)
    colors = ["#555555"] + ["#1f77b4" if str(r["method"]).startswith("decoupled") else "#ff7f0e" for r in comps]
    a1.barh(y, clean(speedup), color=colors)
    a1.axvline(1.0, color="k", lw=0.8)
    good = [v for v in speedup if v == v and v > 0]
    if good and max(good) / min(good) > 10:      # speed-ups of 0.1× and 5× both readable
        a1.set_xscale("log")
        a1.set_xlim(min(good) / 1.5, max(max(good), 1.0) * 2.0)
    elif good:
        a1.set_xlim(0, max(max(good), 1.0) * 1.18)   # room for the value labels
    for yi, v in zip(y, speedup):
        if v == v:
            a1.annotate(f"{v:.2g}×", (v, yi), xytext=(3, 0), textcoords="offset points", va="center", fontsize=7)
    a1.set_xlabel("speed-up over the exact reference (×; < 1 = slower)")
    a1.set_yticks(y, labels)
    a1.invert_yaxis()
    a2.barh([v - 0.2 for v in y], clean(r1), height=0.4, label="recall@1", color="#2ca02c")
    a2.barh([v + 0.2 for v in y], clean(exact), height=0.4, label="exact-NN rate", color="#9467bd")
    a2.set_xlim(0, 1.05)
    a2.set_xlabel("accuracy (fraction of queries)")
    a2.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    a3.barh(y, clean(ratio), color="#8c564b")
    a3.set_xlim(left=min([1.0] + [v for v in ratio if v == v]) * 0.995)
    a3.set_xlabel("mean distance ratio (returned / true)")
    fig.suptitle(f"{dataset} / {query_set}: decoupled & paired-joint search vs {ref_text}")
    name = save(fig, out_dir, f"tradeoff_{slug(dataset, query_set, 'k' + metrics.k_text(k))}.png")
    return {
        "id": f"tradeoff:{dataset}:{query_set}", "file": name, "kind": "tradeoff",
        "dataset": dataset, "query_set": query_set, "k": k, "reference": metrics.setting_label(ref),
        "title": f"Seed trade-off — {dataset}, {query_set} queries",
        "caption": (f"Top bar: the reference, {ref_text}, latency {ref['latency_us_mean']:.3g} µs. Below: "
                    "decoupled per-joint search (blue) and paired-joint groups by growing group size "
                    "(orange). Left: speed-up; middle: how often the true nearest frame is found; right: how "
                    "much farther the returned frames are than the true ones."),
        "series": {"labels": labels, "group_size": clean([math.nan] + [group_size(r) for r in comps]),
                   "speedup": clean(speedup), "recall_at_1": clean(r1), "exact_nn_rate": clean(exact),
                   "mean_dist_ratio": clean(ratio), "latency_us": clean([r["latency_us_mean"] for r in rows])},
    }
