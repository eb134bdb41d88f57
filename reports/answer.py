"""The answer first: per dataset, one table that says which method to use for each query set at recall@k
>= 0.9, >= 0.99 and exact, and what it costs to run, build and hold; and, with a transitions summary that
carries them, the two sentences of "the method under test in the loop" (issue 31).

The choice: the fastest setting by `latency_us_p50` (single-query calls, one thread), ours and peers'
alike. "Exact" means the registry says so for that spec (the record's `exact` field), not that its recall
happened to be 1; records without the field (older results) fall back to recall = 1. The runner-up is the
fastest setting of any other method, and its ratio is its p50 over the winner's.

Transitions sentences: summary.json may carry an "answer" object (docs/report.md, "The answer first"):
  "answer": {
    "tolerance_eps": {"eps": 0.2, "gap_points": 0.6, "ci95_lo_points": -0.4, "ci95_hi_points": 1.7,
                      "bound_points": 2, "scenarios": 1000},
    "characters": {"frame_budget_us": 1000, "bound_points": 2, "scenarios": 1000,
                   "methods": {"kdtree": {"characters": 64, "ci95_hi_points": 1.8},
                               "brute": {"characters": 16, "ci95_hi_points": 1.9},
                               "lsh": {"characters": null}}}}
`eps` null: no tolerance passed; `characters` null: "none" (N = 1 already fails). Missing or malformed
parts are skipped quietly, as every reader here ignores what it does not know.
"""

from __future__ import annotations

import math

from . import metrics
from .load import _number

TARGETS = ((0.9, "recall@{k} ≥ 0.9"), (0.99, "recall@{k} ≥ 0.99"), ("exact", "exact"))
LATENCY = "latency_us_p50"


def _latency(rec) -> float:
    return _number(rec.get(LATENCY))


def _exact_known(records) -> bool:
    return any(isinstance(r.get("exact"), bool) for r in records)


def qualifies(rec, target, exact_known: bool) -> bool:
    if target == "exact":
        return rec.get("exact") is True if exact_known else metrics.meets(_number(rec.get("recall_at_k")), 1.0)
    return metrics.meets(_number(rec.get("recall_at_k")), target)


def ranked(records, target):
    """The fastest qualifying setting of each method, fastest first: [(series key, record)]."""
    exact_known = _exact_known(records)
    best = {}
    for r in records:
        if not qualifies(r, target, exact_known) or not metrics.finite(_latency(r)):
            continue
        key = metrics.series_key(r)
        if key not in best or _latency(r) < _latency(best[key]):
            best[key] = r
    return sorted(best.items(), key=lambda kv: (_latency(kv[1]), kv[0]))


def _bytes(x) -> str:
    x = _number(x)
    if not math.isfinite(x):
        return "—"
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if x >= size:
            return f"{x / size:.3g} {unit}"
    return f"{int(x)} B"


def _seconds(x) -> str:
    x = _number(x)
    if not math.isfinite(x):
        return "—"
    return f"{x * 1e3:.3g} ms" if x < 1 else f"{x:.3g} s"


def build_cell(rec):
    """(text, cached): the build time; for an index loaded from the cache, the build time its cache entry
    recorded, marked."""
    if (rec.get("index_source") or "built") == "loaded":
        return _seconds(rec.get("cached_build_s")) + " †", True
    return _seconds(rec.get("build_s")), False


def _qps_cell(rec) -> str:
    qps, threads = _number(rec.get("qps_all_threads")), _number(rec.get("threads"))
    if not math.isfinite(qps):
        qps, threads = _number(rec.get("qps")), 1.0
    if not math.isfinite(qps):
        return "—"
    t = int(threads) if math.isfinite(threads) and threads >= 1 else 1
    return f"{qps:,.0f} ({t} thr)"


def _params(rec) -> str:
    """What was asked for: the parameters the config's spec names (config_spec; defaults left out) and the
    query parameters of the setting; "defaults" when neither names any. The full spec is on hover."""
    spec = str(rec.get("config_spec") or "")
    asked = spec[spec.find("(") + 1: spec.rfind(")")] if "(" in spec else ""
    if not spec:   # older records: every build parameter, defaults included
        asked = metrics.param_text(rec.get("build_params") or {})
    q = metrics.param_text(rec.get("query_params") or {})
    text = "; ".join(p for p in (q, asked) if p) or "defaults"   # the query knob first: it survives the cut
    return text if len(text) <= 28 else text[:27] + "…"


def ratio_text(ratio: float) -> str:
    return f"×{ratio:.2f}" if ratio < 10 else f"×{ratio:.0f}"


def full_spec(rec) -> str:
    return metrics.setting_label(rec)


def _num(x, digits=3) -> str:
    x = _number(x)
    if not math.isfinite(x):
        return "—"
    return f"{x:.0f}" if abs(x) >= 10 ** digits else f"{x:.{digits}g}"


HEADERS = ["query set", "target", "method (winner ★)", "p50 µs", "p99 µs", "batch QPS", "build", "index memory",
           "parameters", "runner-up"]


def answer_rows(records, k):
    """Rows for one (dataset, k): per query set and target, the winner and its figures. Each row is
    {"cells": [...], "titles": [...], "winner": record or None, "runner_up": record or None, "ratio": float,
    "cached": bool, "query_set", "target"}."""
    rows = []
    for qs, recs in sorted(metrics.group_by(records, "query_set").items(), key=lambda kv: str(kv[0])):
        for target, label in TARGETS:
            order = ranked(recs, target)
            tlabel = label.format(k=metrics.k_text(k))
            if not order:
                top = max((_number(r.get("recall_at_k")) for r in recs), default=math.nan)
                cells = [str(qs[0]), tlabel, f"none reached (best recall {_num(top, 4)})"] + ["—"] * 7
                rows.append({"cells": cells, "titles": [""] * len(cells), "winner": None, "runner_up": None,
                             "ratio": math.nan, "cached": False, "query_set": qs[0], "target": target})
                continue
            (wkey, w), runner = order[0], (order[1] if len(order) > 1 else None)
            build, cached = build_cell(w)
            ratio = _latency(runner[1]) / _latency(w) if runner and _latency(w) > 0 else math.nan
            runner_text = f"{runner[0]} {ratio_text(ratio)}" if runner else "— (only method)"
            cells = [str(qs[0]), tlabel, f"★ {wkey}", _num(_latency(w)), _num(w.get("latency_us_p99")),
                     _qps_cell(w), build, _bytes(w.get("index_bytes")), _params(w), runner_text]
            titles = [""] * len(cells)
            titles[2] = f"{full_spec(w)} — recall@{metrics.k_text(k)} {_num(w.get('recall_at_k'), 4)}"
            titles[8] = full_spec(w)
            if runner:
                titles[9] = f"{full_spec(runner[1])}: p50 {_num(_latency(runner[1]))} µs"
            rows.append({"cells": cells, "titles": titles, "winner": w, "runner_up": runner[1] if runner else None,
                         "ratio": ratio, "cached": cached, "query_set": qs[0], "target": target})
    return rows


def answer_tables(records):
    """One table per dataset (and k): a row per query set and target. Returns Table dicts with, beside
    "rows", "titles" (hover text per cell), "footnotes" (each winner's full spec) and "rows_info" (the
    chosen records, for tests and figures.json)."""
    plain = [r for r in records if not r.get("scale_of")]
    out = []
    for (ds, k), recs in sorted(metrics.group_by(plain, "dataset", "k").items(), key=lambda kv: tuple(map(str, kv[0]))):
        rows = answer_rows(recs, k)
        specs = []
        for row in rows:
            if row["winner"] is not None:
                spec = full_spec(row["winner"])
                if spec not in specs:
                    specs.append(spec)
                row["cells"][2] += f" [{specs.index(spec) + 1}]"
        foot = [f"[{i + 1}] {s}" for i, s in enumerate(specs)]
        if any(row["cached"] for row in rows):
            foot.append("† loaded from the index cache: the build time its cache entry recorded")
        n = {str(r.get("_file") or metrics.build_label(r)) for r in recs}
        out.append({
            "title": f"{ds} (k = {metrics.k_text(k)}, {len(n)} runs)", "headers": list(HEADERS),
            "rows": [row["cells"] for row in rows], "titles": [row["titles"] for row in rows],
            "footnotes": foot, "caption": "", "class": "answer", "dataset": ds, "k": k,
            "rows_info": [{"query_set": row["query_set"], "target": row["target"],
                           "winner": full_spec(row["winner"]) if row["winner"] else None,
                           "runner_up": full_spec(row["runner_up"]) if row["runner_up"] else None,
                           "ratio": row["ratio"]} for row in rows]})
    return out


ANSWER_NOTE = ("Fastest setting by median single-query latency (p50, one thread; ours and peers alike) reaching each "
               "target; exact = the method's registry trait says exact. Batch QPS: all queries split over the "
               "threads shown. Index memory: bytes beyond the base. Runner-up: the fastest other method and its "
               "p50 over the winner's. Hover a method or its parameters for the full spec (also in the footnotes).")


def transitions_sentences(summary):
    """The transitions answer as sentences (0, 1 or 2), from summary.json's "answer"; [] without it."""
    a = (summary or {}).get("answer") if isinstance(summary, dict) else None
    if not isinstance(a, dict):
        return []
    out = []
    tol = a.get("tolerance_eps")
    if isinstance(tol, dict) and "eps" in tol:
        eps, hi, bound = _number(tol.get("eps")), _number(tol.get("ci95_hi_points")), _number(tol.get("bound_points"))
        bound_txt = f"{bound:g}" if math.isfinite(bound) else "2"
        n = _number(tol.get("scenarios"))
        over = f" over {int(n):,} scenarios" if math.isfinite(n) else ""
        if math.isfinite(eps):
            gap, lo = _number(tol.get("gap_points")), _number(tol.get("ci95_lo_points"))
            interval = (f" (failure gap to brute {gap:+.2g} points, 95% interval [{lo:+.2g}, {hi:+.2g}]{over})"
                        if math.isfinite(gap) and math.isfinite(lo) and math.isfinite(hi) else "")
            out.append(f"Answers within (1+{eps:g}) of the nearest frame transition as well as exact search: "
                       f"the largest E whose failure gap to brute stays within {bound_txt} points at 95%{interval}.")
        else:
            out.append(f"No tolerance E tried keeps the failure gap to brute within {bound_txt} points at 95%{over}.")
    ch = a.get("characters")
    if isinstance(ch, dict) and isinstance(ch.get("methods"), dict) and ch["methods"]:
        budget = _number(ch.get("frame_budget_us"))
        budget_txt = (f"{budget / 1000:g} ms" if math.isfinite(budget) and budget >= 1000 else
                      f"{budget:g} µs" if math.isfinite(budget) else "the")
        parts = []
        items = sorted(ch["methods"].items(), key=lambda kv: -(_number((kv[1] or {}).get("characters"))
                                                                if math.isfinite(_number((kv[1] or {}).get("characters")))
                                                                else 0))
        for spec, m in items:
            n = _number((m or {}).get("characters"))
            parts.append(f"{spec} with {int(n):,}" if math.isfinite(n) else f"{spec} with none")
        first, rest = parts[0], parts[1:]
        text = f"Within a {budget_txt} frame budget, {first.replace(' with ', ' keeps up with ', 1)} characters"
        if rest:
            text += "; " + "; ".join(rest)
        out.append(text + " (the most characters whose failure gap to brute stays within "
                   f"{_number(ch.get('bound_points')) if math.isfinite(_number(ch.get('bound_points'))) else 2:g} points at 95%).")
    return out
