"""Motion matching (docs/motion-matching.md): the report section of the second workload, where the
question is how our exact methods stand against the searches games ship, Holden's box-pruned brute force
(library "holden-mm", method mm-aabb) and Unreal PoseSearch's PCA KNN ("unreal-posesearch", ue-pcaknn).

Which datasets: those whose run files say their features are motion-matching (load.Results.feature_kinds).
Per dataset, from ok search records:
  - sentences: our fastest exact method and its mean latency against mm-aabb's and against ue-pcaknn's
    fastest setting with recall@k >= 0.99 (the issue's targets: >= 10x and >= 3x), on each query set;
  - a table per dataset: each method's fastest exact setting (else its fastest at recall >= 0.99, else its
    best recall), with its ratio to our fastest exact;
  - a figure per dataset: recall@k against mean latency, one panel per query set, every method's frontier.
From stream records of those datasets: speed-up of each warm stream over cold kdtree on the same queries
against the search interval (a search every n frames), with the warm fraction beside each point.
Latencies are means of single-query calls, as the targets are stated.
"""

from __future__ import annotations

import statistics

from . import metrics
from .fig_streams import search_interval
from .plotting import Styles, clean, log_ticks, plt, save, slug
from .tables import fmt, table

PEERS = {"mm-aabb": "Holden's mm-aabb", "ue-pcaknn": "Unreal's ue-pcaknn"}
TARGETS = {"mm-aabb": 10.0, "ue-pcaknn": 3.0}   # issue 38: ours fastest exact >= these multiples
STREAM_TARGET = 5.0                              # warm exact stream every frame at 60 Hz vs cold kdtree
RECALL_FLOOR = 0.99


def mm_datasets(res) -> list[str]:
    return sorted(name for name, kind in res.feature_kinds.items() if kind == "motion-matching")


def _name(r) -> str:
    """Ours by method and query parameters (their build parameters are the registry's defaults here),
    peers with their full setting (the components and candidates are the point)."""
    if metrics.is_peer(r):
        return metrics.setting_label(r)
    q = metrics.param_text(r.get("query_params") or {})
    return f"{metrics.series_key(r)}({q})" if q else metrics.series_key(r)


def _lat(r) -> float:
    return r.get("latency_us_mean", float("nan"))


def _exact(r) -> bool:
    return r.get("exact") is True or (r.get("exact") is None and metrics.meets(r.get("recall_at_k"), 1.0))


def _fastest(records, keep):
    best = None
    for r in records:
        if keep(r) and metrics.finite(_lat(r)) and (best is None or _lat(r) < _lat(best)):
            best = r
    return best


def _plain(records, dataset):
    return [r for r in records if r.get("dataset") == dataset and not r.get("scale_of")]


def comparison(records, dataset, query_set):
    """{'ours': fastest exact record of ours, 'mm-aabb': its fastest exact, 'ue-pcaknn': its fastest at
    recall >= 0.99} on one query set (None where absent)."""
    recs = [r for r in _plain(records, dataset) if r.get("query_set") == query_set]
    return {
        "ours": _fastest(recs, lambda r: not metrics.is_peer(r) and _exact(r)),
        "mm-aabb": _fastest(recs, lambda r: r.get("method") == "mm-aabb" and _exact(r)),
        "ue-pcaknn": _fastest(recs, lambda r: r.get("method") == "ue-pcaknn"
                              and metrics.meets(r.get("recall_at_k"), RECALL_FLOOR)),
    }


def sentences(records, streams, dataset) -> list[str]:
    out = []
    sets = sorted({r.get("query_set") for r in _plain(records, dataset)}, key=str)
    for qs in sets:
        c = comparison(records, dataset, qs)
        ours = c["ours"]
        if ours is None:
            out.append(f"{dataset}, {qs} queries: no exact method of ours ran.")
            continue
        parts = [f"{dataset}, {qs} queries: our fastest exact method is {_name(ours)} at "
                 f"{fmt(_lat(ours))} µs"]
        for peer, name in PEERS.items():
            p = c[peer]
            if p is None:
                what = "exact" if peer == "mm-aabb" else f"recall@k ≥ {RECALL_FLOOR}"
                parts.append(f"{name} did not run or never reached {what}")
                continue
            ratio = _lat(p) / _lat(ours)
            verdict = "meets" if ratio >= TARGETS[peer] else "misses"
            parts.append(f"{ratio:.1f}× faster than {name} ({_name(p)}, {fmt(_lat(p))} µs, "
                         f"recall {fmt(p.get('recall_at_k'))}; {verdict} the ≥ {TARGETS[peer]:g}× target)")
        out.append("; ".join(parts) + ".")
    every = [s for s in streams if s.get("dataset") == dataset and search_interval(s) == 1
             and metrics.finite(s.get("speedup_vs_cold"))]
    if every:
        best = max(every, key=lambda s: s["speedup_vs_cold"])
        rate = best.get("rate_hz")
        verdict = "meets" if best["speedup_vs_cold"] >= STREAM_TARGET else "misses"
        out.append(f"{dataset}, warm exact stream searching every frame at {fmt(rate)} Hz: "
                   f"{_name(best)} at {fmt(best.get('latency_us_mean'))} µs against cold kdtree's "
                   f"{fmt(best.get('cold_latency_us_mean'))}, {best['speedup_vs_cold']:.2f}× "
                   f"({verdict} the ≥ {STREAM_TARGET:g}× target), "
                   f"{'identical answers' if best.get('identical_to_cold') is True else 'ANSWERS DIFFER'}.")
    return out


def standing_table(records, dataset):
    """One row per (query set, method): its fastest exact setting, else its fastest at recall >= 0.99,
    else its best recall; latency and the multiple of our fastest exact."""
    rows = []
    for qs in sorted({r.get("query_set") for r in _plain(records, dataset)}, key=str):
        recs = [r for r in _plain(records, dataset) if r.get("query_set") == qs]
        ours = comparison(records, dataset, qs)["ours"]
        for key, mrecs in sorted(metrics.by_series(recs).items()):
            pick = (_fastest(mrecs, _exact) or _fastest(mrecs, lambda r: metrics.meets(r.get("recall_at_k"), RECALL_FLOOR))
                    or max(mrecs, key=lambda r: r.get("recall_at_k") if metrics.finite(r.get("recall_at_k")) else -1))
            which = "exact" if _exact(pick) else (f"≥ {RECALL_FLOOR}" if metrics.meets(pick.get("recall_at_k"), RECALL_FLOOR)
                                                 else "best recall")
            ratio = _lat(pick) / _lat(ours) if ours is not None and metrics.finite(_lat(pick), _lat(ours)) else None
            rows.append((_lat(pick) if metrics.finite(_lat(pick)) else float("inf"), qs, [
                qs, key + (" (peer)" if metrics.is_peer(pick) else ""), metrics.setting_label(pick), which,
                fmt(_lat(pick)), fmt(pick.get("latency_us_p99")), fmt(pick.get("recall_at_k")),
                fmt(ratio, 3) if ratio is not None else "—"]))
    rows.sort(key=lambda t: (str(t[1]), t[0]))
    return table(f"Motion matching on {dataset}: where each method stands",
                 ["query set", "method", "setting", "chosen as", "mean µs", "p99 µs", "recall@k",
                  "× our fastest exact"], [r[2] for r in rows],
                 "Each method's fastest exact setting, else its fastest with recall@k ≥ 0.99, else its best "
                 "recall; mean single-query latency (1 thread) in one run. Peers: Holden's box-pruned brute "
                 "force (mm-aabb) and Unreal PoseSearch's PCA KNN (ue-pcaknn), written here from their "
                 "published descriptions.")


def frontier_figure(records, dataset, out_dir, styles: Styles):
    recs = _plain(records, dataset)
    sets = sorted({r.get("query_set") for r in recs}, key=str)
    if not sets:
        return None
    k = recs[0].get("k")
    fig, axes = plt.subplots(1, len(sets), figsize=(5.6 * len(sets) + 2.4, 4.4), layout="constrained",
                             squeeze=False)
    series = {}
    lats = [x for r in recs for x in [_lat(r)] if metrics.finite(x) and x > 0]
    for ax, qs in zip(axes[0], sets):
        for key, mrecs in sorted(metrics.by_series([r for r in recs if r.get("query_set") == qs]).items()):
            peer = metrics.is_peer(mrecs[0])
            fr = metrics.pareto_frontier(((_lat(r), r.get("recall_at_k")) for r in mrecs), maximize_y=True)
            c, m = styles.color(key), styles.marker(key)
            ax.scatter([_lat(r) for r in mrecs], [r.get("recall_at_k") for r in mrecs], marker=m, s=14, alpha=0.4,
                       facecolors="none" if peer else c, edgecolors=c, linewidths=0.8 if peer else 0)
            if fr:
                ax.plot([p[0] for p in fr], [p[1] for p in fr], "--" if peer else "-", color=c, marker=m, ms=4.5,
                        mfc="none" if peer else c, label=key + (" (peer)" if peer else ""))
            series[f"{qs}/{key}"] = {"peer": peer, "frontier": [list(p) for p in fr],
                                     "settings": [metrics.setting_label(r) for r in mrecs],
                                     "latency_us": clean([_lat(r) for r in mrecs]),
                                     "recall_at_k": clean([r.get("recall_at_k") for r in mrecs])}
        ax.set_xscale("log")
        if lats:
            ax.set_xlim(*log_ticks(ax.xaxis, min(lats), max(lats)))
        ax.set_xlabel("single-query latency, mean (µs, log)")
        ax.set_ylabel(f"recall@{metrics.k_text(k)}")
        ax.set_title(f"{qs} queries")
    handles, labels = axes[0][0].get_legend_handles_labels()
    seen = dict(zip(labels, handles))
    for ax in axes[0][1:]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    axes[0][-1].legend(list(seen.values()), list(seen), loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.suptitle(f"Motion matching on {dataset}: recall against latency, ours and the searches games ship")
    file = save(fig, out_dir, f"motion_matching_{slug(dataset)}.png")
    return {"id": f"motion-matching:{dataset}", "file": file, "kind": "motion-matching", "dataset": dataset,
            "title": f"Motion matching — {dataset}: the recall-against-latency frontier",
            "caption": ("Every point one setting; lines join each method's Pareto frontier (up-left is better). "
                        "Ours solid with filled markers, peers dashed with open ones. Mean single-query latency, "
                        "1 thread, one run."),
            "series": series}


def stream_interval_figure(streams, dataset, out_dir, styles: Styles):
    recs = [s for s in streams if s.get("dataset") == dataset and metrics.finite(s.get("speedup_vs_cold"))]
    if not recs:
        return None
    fig, ax = plt.subplots(figsize=(7.5, 4.4), layout="constrained")
    series = {}
    by = {}
    for s in recs:
        by.setdefault((_name(s), s.get("rate_hz")), {}).setdefault(search_interval(s), []).append(s)
    for (label, rate), pts in sorted(by.items(), key=lambda kv: (kv[0][0], str(kv[0][1]))):
        xs = sorted(pts)
        ys = [statistics.median(x["speedup_vs_cold"] for x in pts[i]) for i in xs]
        wf = [statistics.median(x.get("warm_fraction", float("nan")) for x in pts[i]) for i in xs]
        key = metrics.series_key(pts[xs[0]][0])
        ax.plot(xs, ys, "-", marker=styles.marker(key), color=styles.color(key), ms=5, label=f"{label} at {fmt(rate)} Hz")
        for x, y, w in zip(xs, ys, wf):
            ax.annotate(f"{100 * w:.0f}% warm", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=6)
        series[f"{label}@{rate}"] = {"interval": xs, "speedup_vs_cold": clean(ys), "warm_fraction": clean(wf),
                                     "identical_to_cold": [all(x.get("identical_to_cold") is True for x in pts[i])
                                                           for i in xs]}
    ax.axhline(1.0, color="grey", lw=0.8)
    ax.axhline(STREAM_TARGET, color="grey", lw=0.8, ls=":")
    ax.annotate(f"target {STREAM_TARGET:g}× (every frame)", (1, STREAM_TARGET), textcoords="offset points",
                xytext=(2, 3), fontsize=7, color="grey")
    ticks = sorted({i for pts in by.values() for i in pts})
    ax.set_xscale("log")
    ax.set_xticks(ticks, [str(t) for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel("search interval (frames between searches, log)")
    ax.set_ylabel("speed-up over cold kdtree (same run, same queries)")
    ax.legend(loc="center right", frameon=False)
    ax.set_title(f"Motion-matching streams on {dataset}: warm exact search against the search interval")
    file = save(fig, out_dir, f"motion_matching_streams_{slug(dataset)}.png")
    return {"id": f"motion-matching-streams:{dataset}", "file": file, "kind": "motion-matching-streams",
            "dataset": dataset, "title": f"Motion-matching streams — {dataset}",
            "caption": ("Held-out clips searched as a game does, every 1, 5 or 10 frames, the desired trajectory "
                        "the clip's future plus a player's noise; mean latency of cold kdtree over that of the "
                        "method's warm stream on the same queries in the same run, with the fraction of queries "
                        "answered from the warm state beside each point."),
            "series": series}


def stream_table(streams, datasets):
    rows = []
    for s in sorted((s for s in streams if s.get("dataset") in datasets and metrics.finite(s.get("speedup_vs_cold"))),
                    key=lambda s: (str(s.get("dataset")), metrics.setting_label(s), search_interval(s))):
        rows.append([s.get("dataset"), metrics.setting_label(s), fmt(s.get("rate_hz")), fmt(search_interval(s)),
                     fmt(s.get("n_query")), fmt(s.get("latency_us_mean")), fmt(s.get("cold_latency_us_mean")),
                     fmt(s.get("speedup_vs_cold")), fmt(s.get("warm_fraction")), fmt(s.get("identical_to_cold")),
                     fmt(s.get("step_m_median")), fmt(s.get("kth_dist_m_median"))])
    return table("Motion-matching streams: warm exact search against cold kdtree",
                 ["dataset", "method", "rate (Hz)", "interval (frames)", "queries", "stream µs", "cold µs",
                  "speed-up", "warm fraction", "identical", "step median", "k-th dist median"], rows,
                 "Steps and distances in normalised feature units. Identical = every id and distance bit equal "
                 "to cold kdtree's.")
