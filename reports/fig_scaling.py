"""Scaling: build time (s), index memory (bytes) and single-query latency (µs) against database size n
(log-log), one figure per (base dataset, query set, k) of the scaling runs (records with `scale_of`).

Each line is one built configuration (method + build params; latency lines also fix the query params);
the legend gives its fitted growth exponent b in y ~ c·n^b (least-squares slope in log-log). Repeated
runs of one configuration at one n are reduced to their median. Each size is labelled under the axes by
how its rows were made (records' `rows_made`: subset, all rows, + mirrored, resampled), and the exact
methods' latency exponents are listed apart (figure keys `rows_made`, `exact_latency_exponents`).
"""

from __future__ import annotations

import statistics

from . import metrics
from .plotting import Styles, clean, plt, save, slug

PANELS = (("build_s", "build time (s)", metrics.build_label),
          ("index_bytes", "index memory (bytes)", metrics.build_label),
          ("latency_us_mean", "single-query latency, mean (µs)", metrics.setting_label))


def scaling_figures(records, out_dir, styles: Styles):
    scaled = [r for r in records if r.get("scale_of")]
    groups = metrics.group_by(scaled, "scale_of", "query_set", "k")
    figs = []
    for (base, query_set, k), recs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        figs.append(_one(base, query_set, k, recs, out_dir, styles))
    return figs


def curve(recs, field, label_fn):
    """{label: (ns, ys)} with ys the median of `field` per distinct n_base, ns ascending."""
    per = {}
    for r in recs:
        if metrics.finite(r.get("n_base"), r.get(field)):
            per.setdefault(label_fn(r), {}).setdefault(r["n_base"], []).append(r[field])
    out = {}
    for label, by_n in per.items():
        ns = sorted(by_n)
        out[label] = (ns, [statistics.median(by_n[n]) for n in ns])
    return out


def rows_made(recs):
    """{n_base: how those rows were made} from the records that say it (scaling runs since issue 14)."""
    out = {}
    for r in recs:
        if metrics.finite(r.get("n_base")) and isinstance(r.get("rows_made"), str):
            out.setdefault(r["n_base"], r["rows_made"])
    return dict(sorted(out.items()))


def _one(base, query_set, k, recs, out_dir, styles):
    made_by_n = rows_made(recs)
    fig, axes = plt.subplots(1, 3, layout='constrained', figsize=(14, 4.2 + (0.8 if made_by_n else 0)))
    series = {}
    for ax, (field, ylabel, label_fn) in zip(axes, PANELS):
        panel = {}
        for label, (ns, ys) in sorted(curve(recs, field, label_fn).items()):
            key = metrics.series_key(next(r for r in recs if label_fn(r) == label))
            b = metrics.growth_exponent(ns, ys)
            positive = sum(1 for y in ys if y > 0)
            note = (f"b={b:.2f}" if b == b else "(one size)" if positive == 1 else
                    "(no positive values: not on a log axis)" if positive == 0 else "(one size)")
            ax.plot(ns, ys, "-", marker=styles.marker(key), color=styles.color(key), ms=4, label=f"{label}  {note}")
            panel[label] = {"n": clean(ns), "y": clean(ys), "exponent": None if b != b else b}
        ax.set_xscale("log")
        ax.set_yscale("log")
        for n, made in made_by_n.items():  # how each size's rows were made, under the axis
            ax.annotate(made, (n, 0), xycoords=("data", "axes fraction"), xytext=(0, -28), textcoords="offset points",
                        rotation=90, ha="center", va="top", fontsize=5, color="0.35")
        ax.set_xlabel("database size n (frames, log)", labelpad=52 if made_by_n else 4)
        ax.set_ylabel(ylabel + ", log")
        ax.legend(loc="upper left", fontsize=6)
        series[field] = panel
    exact = {label: v["exponent"] for label, v in series["latency_us_mean"].items()
             if any(r.get("exact") is True and metrics.setting_label(r) == label for r in recs)}
    fig.suptitle(f"Scaling on {base} ({query_set} queries): growth exponent b in y ~ n^b")
    kt = "k" + metrics.k_text(k)
    name = save(fig, out_dir, f"scaling_{slug(base, query_set, kt)}.png")
    return {"id": f"scaling:{base}:{query_set}", "file": name, "kind": "scaling", "dataset": base,
            "query_set": query_set, "k": k, "title": f"Scaling — {base}, {query_set} queries",
            "caption": ("Build time, measured index memory and mean single-query latency against database "
                        "size, log-log. b is the least-squares slope of log y on log n (1 = linear)."
                        + (" Exact methods' latency exponents: " + ", ".join(
                            f"{label} b={b:.2f}" for label, b in sorted(exact.items()) if b is not None) + "."
                           if any(b is not None for b in exact.values()) else "")
                        + (" Under each size: how its rows were made." if made_by_n else "")),
            "series": series, "rows_made": {str(int(n)): m for n, m in made_by_n.items()},
            "exact_latency_exponents": exact}
