"""Recall@k and mean distance ratio against single-query latency, one figure per (dataset, query set, k).

Input: ok search records (not scaling runs). x = latency_us_mean (µs, mean single-query latency, log
axis); left y = recall_at_k (tie-tolerant, 0..1), right y = mean_dist_ratio (returned / true distance,
>= 1). Every record is a faint point; each method's Pareto frontier is a line (ours solid with filled
markers, peers dashed with open ones).
"""

from __future__ import annotations

from . import metrics
from .plotting import Styles, clean, log_ticks, plt, save, slug


def accuracy_figures(records, out_dir, styles: Styles):
    """Returns a list of FigureInfo dicts (see plotting.py), one per (dataset, query_set, k)."""
    figs = []
    plain = [r for r in records if not r.get("scale_of")]
    groups = metrics.group_by(plain, "dataset", "query_set", "k")
    for (dataset, query_set, k), recs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        figs.append(_one(dataset, query_set, k, recs, out_dir, styles))
    return figs


def _one(dataset, query_set, k, recs, out_dir, styles):
    k_text = metrics.k_text(k)
    fig, (ax_r, ax_d) = plt.subplots(1, 2, figsize=(12, 4.2), layout="constrained")
    series = {}
    for key, mrecs in sorted(metrics.by_series(recs).items()):
        peer = metrics.is_peer(mrecs[0])
        lat = [r["latency_us_mean"] for r in mrecs]
        rec_k = [r["recall_at_k"] for r in mrecs]
        ratio = [r["mean_dist_ratio"] for r in mrecs]
        fr_r = metrics.pareto_frontier(zip(lat, rec_k), maximize_y=True)
        fr_d = metrics.pareto_frontier(zip(lat, ratio), maximize_y=False)
        c, m, ls = styles.color(key), styles.marker(key), "--" if peer else "-"
        for ax, ys, fr in ((ax_r, rec_k, fr_r), (ax_d, ratio, fr_d)):
            # peers: open markers (as on the interactive page), ours filled
            ax.scatter(lat, ys, marker=m, s=14, alpha=0.45, facecolors="none" if peer else c, edgecolors=c,
                       linewidths=0.8 if peer else 0)
            if fr:
                ax.plot([p[0] for p in fr], [p[1] for p in fr], ls, color=c, marker=m, ms=4.5,
                        mfc="none" if peer else c, label=key + (" (peer)" if peer else ""))
        series[key] = {
            "peer": peer, "settings": [metrics.setting_label(r) for r in mrecs],
            "latency_us": clean(lat), "recall_at_k": clean(rec_k), "mean_dist_ratio": clean(ratio),
            "frontier_recall": [list(p) for p in fr_r], "frontier_dist_ratio": [list(p) for p in fr_d],
        }
    lats = [x for r in recs for x in [r.get("latency_us_mean")] if metrics.finite(x) and x > 0]
    for ax in (ax_r, ax_d):
        ax.set_xscale("log")
        if lats:
            ax.set_xlim(*log_ticks(ax.xaxis, min(lats), max(lats)))
        ax.set_xlabel("single-query latency, mean (µs, log)")
    ax_r.set_ylabel(f"recall@{k_text}")
    ax_d.set_ylabel("mean distance ratio (returned / true)")
    ax_r.set_title(f"{dataset} / {query_set}: recall@{k_text} vs latency")
    ax_d.set_title(f"{dataset} / {query_set}: distance ratio vs latency")
    handles, labels = ax_r.get_legend_handles_labels()
    ax_d.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    name = save(fig, out_dir, f"accuracy_{slug(dataset, query_set, 'k' + k_text)}.png")
    # A run is one index built (one run file); its query settings are sweep points of it.
    runs = len({str(r.get("_file") or metrics.build_label(r)) for r in recs})
    return {
        "id": f"accuracy:{dataset}:{query_set}:k{k_text}", "file": name, "kind": "accuracy",
        "dataset": dataset, "query_set": query_set, "k": k,
        "title": f"Accuracy vs latency — {dataset}, {query_set} queries, k = {k_text}",
        "caption": (f"Every point is one setting (build × query parameters); lines join each method's Pareto "
                    f"frontier (up-left is better for recall, down-left for distance ratio). Latency is the "
                    f"mean single-query time. Peers dashed. {runs} runs, {len(recs)} settings."),
        "series": series,
    }

