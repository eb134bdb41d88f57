"""The transitions result a user can act on (docs/transitions.md, "The method in the loop"), from the
summaries of several runs pooled over their scenarios:

- the (1+E) tolerance: the largest E whose ratio(eps=E) failure gap to brute (paired per scenario, in
  the same in-loop run) has its 95% upper bound at most 2 points (make transitions-ladder);
- characters per frame budget: per method, the largest N (characters sharing the per-frame search
  budget) at which its failure gap to brute with unlimited time (a brute-only run with its latency
  fixed at 0) has its 95% upper bound at most 2 points, every smaller N passing too; "none" when N = 1
  already fails (make transitions-load).

Gaps are failure-rate differences (fail = 1 − success) over the scenarios both sides ran, each distinct
scenario id once; intervals are percentile bootstraps of the paired differences (10,000 resamples,
numpy default_rng(seed)). `python -m reports.transition_answer DIR... [--out answer.json]` prints the
sentences and writes the figures.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys

import numpy as np

TOLERANCE_POINTS = 2.0
_RATIO = re.compile(r"^ratio\(eps=([0-9.]+)\)$")


def _config(doc):
    return (doc or {}).get("config") or {}


def _records(doc, method):
    """{scenario_id: failed (0/1)} of one method's records in a summary."""
    return {s["scenario_id"]: 0.0 if s.get("success") else 1.0
            for s in (doc or {}).get("scenarios") or [] if s.get("method") == method and s.get("scenario_id")}


def paired_gap(pairs, resamples=10_000, seed=12):
    """(mean, lo, hi, n) of the paired differences a − b (fractions) over `pairs` [(a, b), ...]; the
    95% interval from a percentile bootstrap. None for no pairs."""
    if not pairs:
        return None
    d = np.array([a - b for a, b in pairs], dtype=float)
    rng = np.random.default_rng(seed)
    means = np.concatenate([d[rng.integers(0, len(d), size=(min(1000, resamples - i), len(d)))].mean(axis=1)
                            for i in range(0, resamples, 1000)])
    return float(d.mean()), float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5)), len(d)


def _seeds(docs):
    return sorted({_config(d).get("seed") for d in docs if _config(d).get("seed") is not None})


def _seed_text(seeds):
    if not seeds:
        return "no seed recorded"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 2:
        return f"seeds {seeds[0]}–{seeds[-1]}"
    return "seeds " + ", ".join(str(s) for s in seeds)


def tolerance(docs, points=TOLERANCE_POINTS):
    """The (1+E) ladder pooled over in-loop runs that ran brute and ratio(eps=E) methods side by side:
    {"per_eps": [{"eps", "mean", "lo", "hi", "n"}...] (E ascending), "largest_eps" (None: not even the
    smallest), "monotone" (the gap's mean never falls as E grows), "seeds", "scenarios"}; None without
    such runs."""
    pairs = {}  # eps -> {scenario: (failed_ratio, failed_brute)}
    used = []
    for d in docs:
        if _config(d).get("handoff") != "in-loop":
            continue
        methods = _config(d).get("methods") or []
        eps = {m: float(_RATIO.match(m).group(1)) for m in methods if _RATIO.match(m)}
        if not eps or "brute" not in methods:
            continue
        used.append(d)
        brute = _records(d, "brute")
        for m, e in eps.items():
            for sid, f in _records(d, m).items():
                if sid in brute:
                    pairs.setdefault(e, {})[sid] = (f, brute[sid])
    if not pairs:
        return None
    per = []
    for e in sorted(pairs):
        g = paired_gap(list(pairs[e].values()))
        per.append({"eps": e, "mean": g[0], "lo": g[1], "hi": g[2], "n": g[3]})
    largest = None
    for row in per:  # the largest E below which every rung passes
        if 100 * row["hi"] <= points:
            largest = row["eps"]
        else:
            break
    means = [r["mean"] for r in per]
    return {"per_eps": per, "largest_eps": largest, "monotone": all(b >= a for a, b in zip(means, means[1:])),
            "seeds": _seeds(used), "scenarios": max(r["n"] for r in per), "points": points}


def characters(docs, points=TOLERANCE_POINTS):
    """Characters per frame budget, pooled over in-loop runs with --characters N (latencies charged) and
    brute-only runs with brute's latency fixed at 0 (the reference, paired by scenario id):
    {"per_method": {method: {"per_n": [{"n_characters", "mean", "lo", "hi", "n", "success", "delay_frames",
    "time_to_search_s"}...], "largest_n": N or None}}, "budget_us", "seeds"}; None without both kinds."""
    reference = {}
    loaded = {}  # method -> N -> {scenario: failed}
    extra = {}   # method -> N -> [records]
    used = []
    budget = None
    for d in docs:
        c = _config(d)
        if c.get("handoff") != "in-loop":
            continue
        methods = c.get("methods") or []
        lat = c.get("latency_us") or {}
        if methods == ["brute"] and lat.get("brute") == 0:
            reference.update(_records(d, "brute"))
            used.append(d)
            continue
        if any(_RATIO.match(m) for m in methods) or not isinstance(c.get("characters"), int):
            continue
        if any(lat.get(m) == 0 for m in methods):  # a run with a latency fixed at 0 is no load point
            continue
        n = c["characters"]
        budget = c.get("frame_budget_us", budget)
        used.append(d)
        for m in methods:
            loaded.setdefault(m, {}).setdefault(n, {}).update(_records(d, m))
            extra.setdefault(m, {}).setdefault(n, []).extend(
                s for s in d.get("scenarios") or [] if s.get("method") == m)
    if not reference or not loaded:
        return None
    per_method = {}
    for m, by_n in loaded.items():
        rows, largest, ok = [], None, True
        for n in sorted(by_n):
            g = paired_gap([(f, reference[s]) for s, f in by_n[n].items() if s in reference])
            if g is None:
                continue
            recs = extra[m][n]
            mean_of = (lambda k: float(np.mean([r[k] for r in recs if isinstance(r.get(k), (int, float))]))
                       if any(isinstance(r.get(k), (int, float)) for r in recs) else None)
            rows.append({"n_characters": n, "mean": g[0], "lo": g[1], "hi": g[2], "n": g[3],
                         "success": 1 - float(np.mean(list(by_n[n].values()))),
                         "delay_frames": mean_of("handoff_delay_frames"), "time_to_search_s": mean_of("time_to_search_s")})
            ok = ok and 100 * g[2] <= points
            if ok:
                largest = n
        # Beside it, how far the method keeps up once a frame of delay is paid: the largest N whose gap
        # to the method's own smallest N stays within the bound (every N between passing too).
        base_n = min(by_n)
        kept, ok = base_n, True
        for n in sorted(by_n):
            if n == base_n:
                continue
            g = paired_gap([(f, by_n[base_n][s]) for s, f in by_n[n].items() if s in by_n[base_n]])
            ok = ok and g is not None and 100 * g[2] <= points
            if ok:
                kept = n
        per_method[m] = {"per_n": rows, "largest_n": largest, "smallest_n": base_n, "keeps_up_to_n": kept}
    return {"per_method": per_method, "budget_us": budget, "seeds": _seeds(used), "points": points}


def _pts(x):
    return f"{100 * x:+.1f}"


def sentences(tol, chars):
    """The result as sentences (the report's transitions section opens with them)."""
    out = []
    if tol:
        per = {r["eps"]: r for r in tol["per_eps"]}
        where = f"{tol['scenarios']} scenarios, {_seed_text(tol['seeds'])}"
        if tol["largest_eps"] is None:
            r = tol["per_eps"][0]
            out.append(f"Even answers within (1+{r['eps']:g}) of the nearest frame transition worse than exact search: "
                       f"{_pts(r['mean'])} points of failures [{_pts(r['lo'])}, {_pts(r['hi'])}] ({where}).")
        else:
            r = per[tol["largest_eps"]]
            s = (f"Answers within (1+{r['eps']:g}) of the nearest frame transition as well as exact search: "
                 f"{_pts(r['mean'])} points of failures [{_pts(r['lo'])}, {_pts(r['hi'])}], within {tol['points']:g} "
                 f"points ({where})")
            nxt = [x for x in tol["per_eps"] if x["eps"] > r["eps"]]
            if nxt:
                s += (f"; at (1+{nxt[0]['eps']:g}) the gap is {_pts(nxt[0]['mean'])} "
                      f"[{_pts(nxt[0]['lo'])}, {_pts(nxt[0]['hi'])}]")
            out.append(s + ".")
    if chars:
        parts = []
        order = sorted(chars["per_method"].items(), key=lambda kv: -(kv[1]["largest_n"] or 0))
        for m, v in order:
            parts.append(f"{m} with {v['largest_n']}" if v["largest_n"] else f"{m} with none (it fails at N = 1)")
        budget = chars.get("budget_us") or 1000
        out.append(f"Within a {budget / 1000:g} ms frame budget shared by N characters, the largest N whose failures "
                   f"stay within {chars['points']:g} points of exact search with unlimited time (95% upper bound): "
                   + "; ".join(parts) + f" ({_seed_text(chars['seeds'])}).")
        keep = sorted(chars["per_method"].items(), key=lambda kv: -kv[1]["keeps_up_to_n"])
        out.append(f"Against its own {keep[0][1]['smallest_n']}-character run (its one frame of delay paid), each method "
                   f"keeps up (failures within {chars['points']:g} points, 95% upper bound) with: "
                   + "; ".join(f"{m} {v['keeps_up_to_n']}" for m, v in keep) + " characters.")
    return out


def answer(docs):
    """{"tolerance", "characters", "sentences"} from transition summaries; None when neither result can
    be computed."""
    docs = [d for d in docs or [] if isinstance(d, dict)]
    tol, chars = tolerance(docs), characters(docs)
    if tol is None and chars is None:
        return None
    return {"tolerance": tol, "characters": chars, "sentences": sentences(tol, chars)}


def _load(path):
    for p in (os.path.join(path, "summary.json"), os.path.join(path, "transitions", "summary.json"), path):
        if os.path.isfile(p):
            with open(p) as f:
                return json.load(f)
    raise FileNotFoundError(f"{path}: no summary.json (give a transitions output folder or its results folder)")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m reports.transition_answer", description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", help="transitions output folders (or results folders holding transitions/)")
    ap.add_argument("--out", help="write the figures as JSON here")
    a = ap.parse_args(argv)
    docs = []
    for d in a.dirs:
        try:
            docs.append(_load(d))
        except (OSError, ValueError) as e:
            print(f"transition_answer: skipped {d}: {e}", file=sys.stderr)
    res = answer(docs)
    if res is None:
        print("transition_answer: no ladder runs (ratio(eps=E) beside brute, in-loop) and no load runs "
              "(--characters N with a brute-only run at latency 0) among the inputs", file=sys.stderr)
        return 1
    for s in res["sentences"]:
        print(s)
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as f:
            json.dump(res, f, indent=1, default=lambda x: None if isinstance(x, float) and not math.isfinite(x) else x)
        os.replace(tmp, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
