"""Derived numbers: Pareto frontiers, best setting at a recall target, growth exponents, baseline ratios.

All functions are pure (lists/dicts in, lists/dicts out) so tests can check them on hand-made cases.
"""

from __future__ import annotations

import math
import re
import statistics
from collections import defaultdict

RECALL_TARGETS = (0.9, 0.99, 1.0)
EXACT_TOL = 1e-9          # recall >= 1 - EXACT_TOL counts as exact (recall is a mean of 0/1 hits)
SAME_BAND = 1.10          # baseline ratio within [1/1.1, 1.1] counts as "about the same"


def finite(*xs: float) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


def pareto_frontier(points, maximize_y: bool = True):
    """Pareto frontier of (x, y) points where smaller x is better (latency) and y is better when larger
    (recall; maximize_y=True) or smaller (distance ratio; maximize_y=False).

    Returns the non-dominated points sorted by increasing x; non-finite points are ignored; of several
    points with equal x only the best y is kept; a point that only ties the best y so far is dominated.
    """
    pts = [(float(x), float(y)) for x, y in points if finite(x, y)]
    sign = -1.0 if maximize_y else 1.0           # sort so the best y comes first within equal x
    pts.sort(key=lambda p: (p[0], sign * p[1]))
    frontier, best = [], None
    for x, y in pts:
        if best is None or (y > best if maximize_y else y < best):
            frontier.append((x, y))
            best = y
    return frontier


def param_text(params: dict) -> str:
    return ",".join(f"{k}={params[k]}" for k in sorted(params))


def series_key(rec: dict) -> str:
    """The name a method is plotted under: the registry name, prefixed by the peer library when the
    name does not already say it (e.g. faiss 'hnsw' -> 'faiss/hnsw'; 'flann_kdtree' stays)."""
    method, lib = str(rec.get("method")), str(rec.get("library") or "posebench")
    if lib in ("posebench", "") or method.lower().startswith(lib.lower()):
        return method
    return f"{lib}/{method}"


def build_label(rec: dict) -> str:
    """Method plus build parameters: identifies one built index."""
    b = param_text(rec.get("build_params") or {})
    return f"{series_key(rec)}({b})" if b else series_key(rec)


def setting_label(rec: dict) -> str:
    """Method, build and query parameters: identifies one point of a sweep."""
    b, q = param_text(rec.get("build_params") or {}), param_text(rec.get("query_params") or {})
    if b and q:
        return f"{series_key(rec)}({b}; {q})"
    return f"{series_key(rec)}({b or q})" if (b or q) else series_key(rec)


def is_peer(rec: dict) -> bool:
    return str(rec.get("library") or "posebench") != "posebench"


def _key_value(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v   # NaN != NaN would split groups


def natural_key(text: str):
    """Sort key that orders numbers inside text by value: 'kj=8' < 'kj=32' < 'kj=128'."""
    return [(0, float(t), "") if t[:1].isdigit() else (1, 0.0, t)
            for t in re.findall(r"\d+(?:\.\d+)?|\D+", str(text))]


def group_by(records, *keys):
    """dict: tuple of record[key] for keys (NaN/absent -> None) -> list of records (insertion order kept)."""
    out = defaultdict(list)
    for r in records:
        out[tuple(_key_value(r.get(k)) for k in keys)].append(r)
    return dict(out)


def k_text(k) -> str:
    """k as text for titles and file names; '?' when the records do not say."""
    return str(int(k)) if finite(k) else "?"


def meets(recall: float, target: float) -> bool:
    return finite(recall) and recall >= target - (EXACT_TOL if target >= 1.0 else 0.0)


def best_at_recall(records, target: float, recall_field: str = "recall_at_k",
                   latency_field: str = "latency_us_mean"):
    """Per series key: the record with the lowest latency among those with recall >= target (exact target
    1.0 allows EXACT_TOL). Returns {series: record or None}; None when the method never reaches it."""
    out = {}
    for r in records:
        key = series_key(r)
        out.setdefault(key, None)
        if not meets(r.get(recall_field, math.nan), target) or not finite(r.get(latency_field, math.nan)):
            continue
        cur = out[key]
        if cur is None or r[latency_field] < cur[latency_field]:
            out[key] = r
    return out


def growth_exponent(ns, ys):
    """Least-squares slope of log(y) against log(n): y ~ c * n^slope. Needs >= 2 distinct positive n with
    positive finite y; returns NaN otherwise."""
    pairs = [(math.log(n), math.log(y)) for n, y in zip(ns, ys) if finite(n, y) and n > 0 and y > 0]
    if len({p[0] for p in pairs}) < 2:
        return math.nan
    mx = sum(p[0] for p in pairs) / len(pairs)
    my = sum(p[1] for p in pairs) / len(pairs)
    sxx = sum((p[0] - mx) ** 2 for p in pairs)
    sxy = sum((p[0] - mx) * (p[1] - my) for p in pairs)
    return sxy / sxx


def comparison_key(rec: dict):
    """What makes a run the 'same' run across two result folders."""
    return (rec.get("dataset"), rec.get("query_set"), _key_value(rec.get("k")), series_key(rec),
            param_text(rec.get("build_params") or {}), param_text(rec.get("query_params") or {}),
            _key_value(rec.get("threads")), rec.get("scale_of"))


def compare_to_baseline(current, baseline, field: str = "latency_us_mean"):
    """Matches ok records by comparison_key. Returns (rows, only_current, only_baseline) where each row is
    {key, setting, dataset, query_set, base, cur, ratio (= base/cur: > 1 means faster now), verdict,
    ratio_vs_brute (ratio divided by brute force's own ratio in the same runs; NaN without brute),
    recall_base, recall_cur}. Rows are sorted fastest-gain first."""
    cur = {comparison_key(r): r for r in current if r.get("status", "ok") == "ok"}
    base = {comparison_key(r): r for r in baseline if r.get("status", "ok") == "ok"}
    brute_cur, brute_base = _brute_latency(current, field), _brute_latency(baseline, field)
    rows = []
    for key in cur.keys() & base.keys():
        c, b = cur[key], base[key]
        if not finite(c.get(field), b.get(field)) or c[field] <= 0:
            continue
        ratio = b[field] / c[field]
        verdict = "faster" if ratio >= SAME_BAND else "slower" if ratio <= 1 / SAME_BAND else "same"
        # The same ratio after dividing out brute force's own change in the same runs: machine load
        # (other jobs on shared cores) slows every method alike, and cancels here.
        where = _where(c)
        bc, bb = brute_cur.get(where), brute_base.get(where)
        norm = ratio * bc / bb if bc and bb and finite(bc, bb) else math.nan
        rows.append({"key": key, "setting": setting_label(c), "dataset": c.get("dataset"),
                     "query_set": c.get("query_set"), "base": b[field], "cur": c[field], "ratio": ratio,
                     "verdict": verdict, "ratio_vs_brute": norm,
                     "recall_base": b.get("recall_at_k"), "recall_cur": c.get("recall_at_k")})
    rows.sort(key=lambda r: (-r["ratio"], str(r["setting"])))
    return rows, len(cur.keys() - base.keys()), len(base.keys() - cur.keys())


def _where(rec):
    return (rec.get("dataset"), rec.get("query_set"), _key_value(rec.get("k")), rec.get("scale_of"))


def _brute_latency(records, field):
    """(dataset, query set, k, scale_of) -> the fastest ok `brute` latency there."""
    out = {}
    for r in records:
        if r.get("method") == "brute" and r.get("status", "ok") == "ok" and finite(r.get(field)) and r[field] > 0:
            w = _where(r)
            out[w] = min(out.get(w, math.inf), r[field])
    return out


def geometric_mean(xs):
    xs = [x for x in xs if finite(x) and x > 0]
    return math.exp(sum(math.log(x) for x in xs) / len(xs)) if xs else math.nan


def by_series(records):
    """dict: series key -> its records (insertion order kept)."""
    out = {}
    for r in records:
        out.setdefault(series_key(r), []).append(r)
    return out


# Tie-tolerant recall@k, mirroring search/recall.h (the C++ definition every result file's recall comes
# from): a returned neighbour counts when its id is >= 0 and its true distance is at most
# d_k * (1 + RECALL_REL_TOL) + RECALL_ABS_TOL, d_k the true k-th distance (the last finite one when the
# base has fewer than k rows; slots past it are not counted). Keep both tolerances equal to the C++ ones.
RECALL_REL_TOL = 1e-4
RECALL_ABS_TOL = 1e-6  # metres


def tie_tolerant_recall(dists, true_dists, k: int, ids=None) -> float:
    """Mean over queries of hits / counted slots. `dists`, `ids`: m rows of k returned values;
    `true_dists`: m rows of at least k ascending true distances (+inf past the base size)."""
    if not dists:
        return 0.0
    total = 0.0
    for q, row in enumerate(dists):
        truth = [float(t) for t in true_dists[q][:k]]
        counted = next((i for i, t in enumerate(truth) if not math.isfinite(t)), len(truth))
        if counted == 0:
            total += 1.0
            continue
        thr = truth[counted - 1] * (1.0 + RECALL_REL_TOL) + RECALL_ABS_TOL
        hits = sum(1 for i, d in enumerate(row[:k]) if (ids is None or ids[q][i] >= 0) and float(d) <= thr)
        total += min(hits, counted) / counted
    return total / len(dists)


def load_vs_build(records):
    """Saved indexes (docs/harness.md, "Index cache"): per (dataset, built index) the build time and the
    time to load the same index from the index cache, where both are known.

    Build time: the median build_s of records whose index_source is "built" (or absent: older results);
    else the median cached_build_s of loaded records (the build time measured when the cache entry was
    written). Load time: the median load_s of loaded records. Each run counts once (its sweep points
    repeat one build: records are reduced per run file `_file` first when present).
    Returns [{"dataset", "label", "n_base", "build_s", "build_from", "load_s", "speedup", "file_bytes"}]
    sorted by dataset and label; build_from is "built" or "cache entry"."""
    per_run = {}
    for r in records:
        if r.get("status", "ok") != "ok" or r.get("scale_of"):
            continue
        key = (str(r.get("dataset")), build_label(r), r.get("_file") or id(r))
        per_run.setdefault(key, r)
    built, cached, loaded, size, rows_n = defaultdict(list), defaultdict(list), defaultdict(list), {}, {}
    for (ds, label, _), r in per_run.items():
        g = (ds, label)
        src = r.get("index_source") or "built"
        if src == "loaded":
            if finite(r.get("load_s")):
                loaded[g].append(float(r["load_s"]))
            if finite(r.get("cached_build_s")):
                cached[g].append(float(r["cached_build_s"]))
        elif src == "built" and finite(r.get("build_s")):
            built[g].append(float(r["build_s"]))
        if finite(r.get("index_file_bytes")):
            size[g] = float(r["index_file_bytes"])
        if finite(r.get("n_base")):
            rows_n[g] = float(r["n_base"])
    out = []
    for g in sorted(loaded, key=lambda t: (t[0], natural_key(t[1]))):
        if g in built:
            b, src = statistics.median(built[g]), "built"
        elif g in cached:
            b, src = statistics.median(cached[g]), "cache entry"
        else:
            continue
        ld = statistics.median(loaded[g])
        out.append({"dataset": g[0], "label": g[1], "n_base": rows_n.get(g, math.nan), "build_s": b,
                    "build_from": src, "load_s": ld, "speedup": b / ld if ld > 0 else math.nan,
                    "file_bytes": size.get(g, math.nan)})
    return out
