"""Transition quality against search latency, and its spread across scenarios.

Input: RESULTS/transitions/summary.json. Per method (summary "methods"): success_rate (0..1),
settle_residual_cm_mean (cm), blend_discontinuity_mean (ratio of the blend's largest joint acceleration
to the clip's own), foot_skate_cm_mean (cm), each against latency_us_mean (µs, log). Per scenario
("scenarios"): the same quantities drawn as box plots per method, methods ordered by mean latency.
"""

from __future__ import annotations

import math
import re

from .load import _number
from .plotting import Styles, clean, plt, save

SUMMARY_PANELS = (("success_rate", "success rate"), ("settle_residual_cm_mean", "settle residual (cm)"),
                  ("blend_discontinuity_mean", "blend discontinuity (× clip's own accel.)"),
                  ("foot_skate_cm_mean", "foot skate during blend (cm)"))
SCENARIO_PANELS = (("latency_us", "search latency (µs, log)"), ("settle_residual_cm", "settle residual (cm)"),
                   ("blend_discontinuity", "blend discontinuity (×)"), ("foot_skate_cm", "foot skate (cm)"),
                   ("time_to_mocap_s", "impact → back on mocap (s)"))


def method_order(summary):
    """Method names ordered by mean search latency (unknown latency last)."""
    ms = summary.get("methods") or []
    return [m["method"] for m in sorted(ms, key=lambda m: (_lat_key(m), str(m["method"])))]


def _lat_key(m):
    v = _number(m.get("latency_us_mean"))
    return v if math.isfinite(v) else math.inf


def quality_vs_latency(summary, out_dir, styles: Styles):
    methods = summary.get("methods") or []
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
    fig, axes = plt.subplots(1, len(SCENARIO_PANELS), layout='constrained', figsize=(16, max(3.5, 0.3 * len(order) + 1.5)),
                             sharey=True)
    series = {}
    for ax, (field, xlabel) in zip(axes, SCENARIO_PANELS):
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
    axes[0].invert_yaxis()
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
