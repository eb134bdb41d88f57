"""Queries per second against recall@k, the ann-benchmarks view: one figure per (dataset, query set, k).

Input: ok search records (not scaling runs). x = recall_at_k (linear), y = qps (one thread, single-query
calls; log). Left panel: the whole recall range; right panel: the 0.9-1 band where the choice is made
(recall = 1 at its right edge, so exact methods stay apart by their QPS). Every setting is a faint point;
each method's Pareto frontier (no other setting of it is both faster and more accurate) is a thin line;
the frontier over all methods is a thick grey line behind them. Legend outside the axes.

Besides the numbers drawn, each FigureInfo records what was actually on the axes after drawing (the
frontier line's points, the labelled y ticks), so a test can check the picture, not only its inputs.
"""

from __future__ import annotations

import math
import os

from . import durable, metrics
from .plotting import Styles, clean, log_ticks, plt, slug

ZOOM = (0.9, 1.0)


def qps_frontier(points):
    """Pareto frontier of (recall, qps) points, both larger-is-better: sorted by increasing recall, QPS
    falling. Non-finite or non-positive QPS points are ignored."""
    pts = [(r, q) for r, q in points if metrics.finite(r, q) and q > 0]
    fr = metrics.pareto_frontier(((1.0 / q, r) for r, q in pts), maximize_y=True)  # latency-like x
    return sorted(((r, 1.0 / x) for x, r in fr), key=lambda p: p[0])


def _log_axis(ax, lo, hi):
    """Log y from the decade below `lo` to the decade above `hi`, with readable ticks (plotting.log_ticks)."""
    ax.set_yscale("log")
    ax.set_ylim(*log_ticks(ax.yaxis, lo, hi))


def qps_figures(records, out_dir, styles: Styles):
    figs = []
    plain = [r for r in records if not r.get("scale_of")]
    for (dataset, query_set, k), recs in sorted(metrics.group_by(plain, "dataset", "query_set", "k").items(),
                                                key=lambda kv: tuple(map(str, kv[0]))):
        f = _one(dataset, query_set, k, recs, out_dir, styles)
        if f is not None:
            figs.append(f)
    return figs


def _qps(rec) -> float:
    q = rec.get("qps")
    if metrics.finite(q) and q > 0:
        return float(q)
    lat = rec.get("latency_us_mean")
    return 1e6 / lat if metrics.finite(lat) and lat > 0 else math.nan


def _one(dataset, query_set, k, recs, out_dir, styles):
    k_text = metrics.k_text(k)
    pts = [(r.get("recall_at_k"), _qps(r)) for r in recs]
    good = [(x, y) for x, y in pts if metrics.finite(x, y) and y > 0]
    if not good:
        return None
    fig, (ax_all, ax_zoom) = plt.subplots(1, 2, figsize=(12, 4.4), layout="constrained")
    series = {}
    for key, mrecs in sorted(metrics.by_series(recs).items()):
        peer = metrics.is_peer(mrecs[0])
        rec_k = [r.get("recall_at_k") for r in mrecs]
        qps = [_qps(r) for r in mrecs]
        fr = qps_frontier(zip(rec_k, qps))
        c, m, ls = styles.color(key), styles.marker(key), "--" if peer else "-"
        for ax in (ax_all, ax_zoom):
            ax.scatter(rec_k, qps, marker=m, s=14, alpha=0.4, facecolors="none" if peer else c, edgecolors=c,
                       linewidths=0.8 if peer else 0)
            if fr:
                ax.plot([p[0] for p in fr], [p[1] for p in fr], ls, color=c, marker=m, ms=4.5, lw=1.2,
                        mfc="none" if peer else c, label=key + (" (peer)" if peer else ""))
        series[key] = {"peer": peer, "settings": [metrics.setting_label(r) for r in mrecs],
                       "recall_at_k": clean(rec_k), "qps": clean(qps), "frontier": [list(p) for p in fr]}
    overall = qps_frontier(good)
    for ax in (ax_all, ax_zoom):
        ax.plot([p[0] for p in overall], [p[1] for p in overall], "-", color="#888888", lw=4, alpha=0.35,
                zorder=0, gid="frontier", label="Pareto frontier, all methods" if ax is ax_all else None)
        _log_axis(ax, min(y for _, y in good), max(y for _, y in good))
        ax.set_xlabel(f"recall@{k_text}")
        ax.set_ylabel("queries per second, 1 thread (log)")
    lo = min(x for x, _ in good)
    ax_all.set_xlim(max(0.0, math.floor(lo * 10) / 10 - 0.02), 1.01)
    ax_zoom.set_xlim(ZOOM[0] - 0.005, ZOOM[1] + 0.005)
    in_zoom = [y for x, y in good if x >= ZOOM[0]]
    if in_zoom:
        _log_axis(ax_zoom, min(in_zoom), max(in_zoom))
    ax_all.set_title(f"{dataset} / {query_set}: QPS vs recall@{k_text}")
    ax_zoom.set_title(f"the {ZOOM[0]:g}–{ZOOM[1]:g} band (up-right is better)")
    handles, labels = ax_all.get_legend_handles_labels()
    ax_zoom.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    # Saved first: saving draws the figure once, and what is read below (tick labels, the legend's place)
    # exists only once it is drawn; a second draw for it alone would double the cost of the figure.
    name = f"qps_{slug(dataset, query_set, 'k' + k_text)}.png"
    try:
        durable.write_with(os.path.join(out_dir, name),
                           lambda tmp: fig.savefig(tmp, bbox_inches="tight", metadata={"Software": None}))
        drawn = {}
        for panel, ax in (("all", ax_all), ("zoom", ax_zoom)):
            lo_y, hi_y = ax.get_ylim()
            ticks = [(float(t.get_loc()), t.label1.get_text()) for t in ax.yaxis.get_major_ticks()
                     if lo_y * (1 - 1e-9) <= t.get_loc() <= hi_y * (1 + 1e-9) and t.label1.get_visible()]
            line = next(l for l in ax.get_lines() if l.get_gid() == "frontier")
            drawn[panel] = {"y_ticks": [[v, s] for v, s in ticks if s], "ylim": [lo_y, hi_y],
                            "frontier": [list(map(float, p)) for p in line.get_xydata()]}
        legend = ax_zoom.get_legend()
        in_axes = legend.get_window_extent().overlaps(ax_zoom.get_window_extent()) if legend else False
    finally:
        plt.close(fig)
    runs = len({str(r.get("_file") or metrics.build_label(r)) for r in recs})
    return {
        "id": f"qps:{dataset}:{query_set}:k{k_text}", "file": name, "kind": "qps",
        "dataset": dataset, "query_set": query_set, "k": k,
        "title": f"QPS vs recall — {dataset}, {query_set} queries, k = {k_text}",
        "caption": (f"ann-benchmarks' view: recall@{k_text} (linear) against single-thread queries per second "
                    f"(log). Thin lines: each method's Pareto frontier; thick grey: the frontier over all methods. "
                    f"Right: the {ZOOM[0]:g}–{ZOOM[1]:g} band; exact methods sit at its right edge. Peers dashed. "
                    f"{runs} runs, {len(recs)} settings."),
        "series": series, "frontier": [list(p) for p in overall], "drawn": drawn, "runs": runs,
        "settings": len(recs), "legend_overlaps_axes": bool(in_axes),
    }
