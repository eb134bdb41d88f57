"""Saved indexes (docs/harness.md, "Index cache"): time to build each index against the time to load it
from the index cache, per dataset and built index, where both are known (metrics.load_vs_build).

One figure per dataset: a pair of horizontal bars per built index on a log time axis, build (solid, the
method's colour) above load (hatched); the label beside the load bar is the build-over-load ratio.
"""

from __future__ import annotations

from . import metrics
from .plotting import Styles, clean, plt, save, slug


def saved_index_figures(records, out_dir, styles: Styles):
    rows = metrics.load_vs_build(records)
    figs = []
    for ds in sorted({r["dataset"] for r in rows}):
        mine = [r for r in rows if r["dataset"] == ds]
        fig, ax = plt.subplots(layout="constrained", figsize=(8, 0.55 * len(mine) + 1.6))
        ys = list(range(len(mine)))[::-1]
        for y, r in zip(ys, mine):
            key = r["label"].split("(", 1)[0]
            color = styles.color(key)
            ax.barh(y + 0.2, r["build_s"], height=0.38, color=color)
            ax.barh(y - 0.2, r["load_s"], height=0.38, color="white", edgecolor=color, hatch="///")
            if metrics.finite(r["speedup"]):
                ax.annotate(f"build / load = {r['speedup']:.3g}", (r["load_s"], y - 0.2), textcoords="offset points",
                            xytext=(4, -3), fontsize=7)
        ax.set_yticks(ys, [r["label"] for r in mine], fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("seconds (log): build (solid) and load from the index cache (hatched)")
        fig.suptitle(f"Saved indexes on {ds}: load time against build time")
        file = save(fig, out_dir, f"saved_{slug(ds)}.png")
        figs.append({"id": f"saved:{ds}", "file": file, "kind": "saved", "dataset": ds,
                     "title": f"Saved indexes — {ds}",
                     "caption": ("Single-threaded build time against the time to load the same index (same spec, "
                                 "same base) from the index cache, which checks the file's header and checksums "
                                 "(`posebench run --index-cache DIR`). Build times come from a built run in these "
                                 "results, else from the cache entry's record of its own build."),
                     "series": {"labels": [r["label"] for r in mine], "build_s": clean([r["build_s"] for r in mine]),
                                "load_s": clean([r["load_s"] for r in mine]),
                                "speedup": clean([r["speedup"] for r in mine]),
                                "build_from": [r["build_from"] for r in mine]}})
    return figs
