"""Streams (docs/streams.md): speed-up of warm-started streams over cold kdtree search() in the same run,
against the stream's frame rate, with the fraction of queries answered from the warm state beside it.

One figure per (dataset, k): left panel speed-up vs rate, one line per (method, source) where the source
is the stream kind without its rate ("heldout", "cross-style-exhausted", "folder:..."); right panel the
warm fraction on the same axes. Colour and marker tell the method, the line's dash the source; the two
legends sit under the panels, where they hide no line. Folder sources have no rate and appear in the table
only. Repeated records of one (method, source, rate) are reduced to their median.
"""

from __future__ import annotations

import re
import statistics

from . import metrics
from .plotting import Styles, clean, plt, save, slug

# Line dash per source: held-out clips solid, the others in the order they sort (matplotlib's names;
# the interactive page passes plotly's).
DASHES = ["-", "--", ":", "-."]
PLOTLY_DASHES = ["solid", "dash", "dot", "dashdot"]


def source_dashes(sources, dashes=DASHES):
    """{source kind: line style}: 'heldout' the first (solid), every other source its own after it."""
    others = sorted(s for s in set(sources) if s != "heldout")
    out = {s: dashes[1 + i % (len(dashes) - 1)] for i, s in enumerate(others)}
    out["heldout"] = dashes[0]
    return out


def source_kind(query_set: str) -> str:
    """'cross-style-exhausted@60hz' -> 'cross-style-exhausted'; 'heldout@60hz-every5' -> 'heldout-every5'
    (a search every 5th frame is another source than every frame); 'folder:ragdoll' stays."""
    head, _, rest = str(query_set).partition("@")
    m = re.search(r"-every(\d+)$", rest)
    return f"{head}-every{m.group(1)}" if m else head


def search_interval(rec) -> int:
    """Frames between searches of a stream record: its "interval", else its source name's -everyN, else 1."""
    if isinstance(rec.get("interval"), int) and rec["interval"] >= 1:
        return rec["interval"]
    m = re.search(r"-every(\d+)$", str(rec.get("query_set", "")))
    return int(m.group(1)) if m else 1


def stream_rows(records):
    """[(dataset, k, method label, source kind, rate or None, record)] of ok stream records, sorted."""
    rows = []
    for r in records:
        if r.get("status", "ok") != "ok" or not metrics.finite(r.get("speedup_vs_cold")):
            continue
        rate = r.get("rate_hz") if metrics.finite(r.get("rate_hz")) else None
        rows.append((str(r.get("dataset")), r.get("k"), metrics.setting_label(r), source_kind(r["query_set"]), rate, r))
    # Sources in natural order: heldout, heldout-every5, heldout-every10.
    rows.sort(key=lambda t: (t[0], str(t[1]), t[2], metrics.natural_key(t[3]), t[4] if t[4] is not None else -1))
    return rows


def stream_figures(records, out_dir, styles: Styles):
    groups = {}
    for ds, k, label, src, rate, r in stream_rows(records):
        if rate is not None:
            groups.setdefault((ds, k), {}).setdefault((label, src), {}).setdefault(rate, []).append(r)
    figs = []
    for (ds, k), lines in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        fig, (ax_s, ax_w) = plt.subplots(1, 2, layout="constrained", figsize=(11, 4.8))
        series = {}
        dashes = source_dashes(src for (_, src) in lines)
        methods = {}
        lowest_warm = 1.0
        for (label, src), by_rate in sorted(lines.items()):
            rates = sorted(by_rate)
            sp = [statistics.median(x["speedup_vs_cold"] for x in by_rate[f]) for f in rates]
            wf = [statistics.median(x.get("warm_fraction", float("nan")) for x in by_rate[f]) for f in rates]
            key = metrics.series_key(by_rate[rates[0]][0])
            style = dashes[src]
            name = f"{label} / {src}"
            methods.setdefault(label, key)
            lowest_warm = min([lowest_warm] + [w for w in wf if metrics.finite(w)])
            ax_s.plot(rates, sp, style, marker=styles.marker(key), color=styles.color(key), ms=5, label=name)
            for x, y, w in zip(rates, sp, wf):
                ax_s.annotate(f"{100 * w:.0f}% warm", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=6)
            ax_w.plot(rates, wf, style, marker=styles.marker(key), color=styles.color(key), ms=5, label=name)
            series[name] = {"rate_hz": clean(rates), "speedup_vs_cold": clean(sp), "warm_fraction": clean(wf),
                            "identical_to_cold": [all(x.get("identical_to_cold") is True for x in by_rate[f])
                                                  for f in rates]}
        ticks = sorted({x for (_, _), by in lines.items() for x in by})
        for ax in (ax_s, ax_w):
            ax.set_xscale("log", base=2)
            ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
            ax.minorticks_off()
        ax_s.axhline(1.0, color="grey", lw=0.8)
        ax_s.set_xlabel("stream frame rate (Hz, log)")
        ax_s.set_ylabel("speed-up over cold kdtree (same run, same queries)")
        # Two legends under the panels: methods by colour and marker, sources by dash.
        handles = [plt.Line2D([], [], color=styles.color(key), marker=styles.marker(key), ms=5, label=label)
                   for label, key in methods.items()]
        handles += [plt.Line2D([], [], color="black", ls=dashes[src], label=src)
                    for src in sorted(dashes, key=lambda x: (x != "heldout", x)) if any(s == src for (_, s) in lines)]
        # Entries fill columns: the methods make the first, the sources the ones after it.
        n_src = len(handles) - len(methods)
        ncol = 1 + -(-n_src // max(1, len(methods)))
        fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=7, frameon=False)
        # Zoomed to the data (the fractions are mostly near 1), never above 1.
        ax_w.set_ylim(max(0.0, min(0.9, lowest_warm - 0.05)), 1.0)
        ax_w.set_xlabel("stream frame rate (Hz, log)")
        ax_w.set_ylabel("fraction of queries answered from the warm state")
        fig.suptitle(f"Streams on {ds}: warm-started exact search vs cold kdtree (k={metrics.k_text(k)})")
        kt = "k" + metrics.k_text(k)
        file = save(fig, out_dir, f"streams_{slug(ds, kt)}.png")
        figs.append({"id": f"streams:{ds}:{kt}", "file": file, "kind": "streams", "dataset": ds, "k": k,
                     "title": f"Streams — {ds}",
                     "caption": ("Mean single-query latency of cold kdtree over that of the method's stream, "
                                 "both on the same queries in the same run (1 = no gain; colour: method, dash: source, as the "
                                 "legends under the panels say); the label beside each point and the right panel give "
                                 "the fraction of queries answered from the warm state without a tree walk."),
                     "series": series})
    return figs
