"""Tables for the report. Each function returns Table dicts {"title", "headers", "rows", "caption"} with
cells already formatted as text (writers only lay them out)."""

from __future__ import annotations

import math

from . import fig_transitions, metrics
from .load import _number, method_list, transition_scores


def fmt(x, digits: int = 3) -> str:
    """Number -> short text; NaN/None -> '—'."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        if not math.isfinite(float(x)):
            return "—"
        if float(x).is_integer() and abs(x) < 1e15:
            return f"{int(x)}"
        if abs(x) >= 10 ** digits:      # 1712.4 -> "1712", not "1.71e+03"
            return f"{x:.0f}"
        return f"{x:.{digits}g}"
    return str(x)


def table(title, headers, rows, caption=""):
    return {"title": title, "headers": list(headers), "rows": [[str(c) for c in r] for r in rows],
            "caption": caption}


def best_at_recall_tables(records):
    """One table per (dataset, query set, k): rows = methods, columns = recall targets; each cell the
    fastest setting reaching that recall@k (latency mean µs, setting), or 'not reached (best r)'."""
    out = []
    plain = [r for r in records if not r.get("scale_of")]
    for (ds, qs, k), recs in sorted(metrics.group_by(plain, "dataset", "query_set", "k").items(),
                                    key=lambda kv: tuple(map(str, kv[0]))):
        best = {t: metrics.best_at_recall(recs, t) for t in metrics.RECALL_TARGETS}
        top = {}
        for r in recs:
            key = metrics.series_key(r)
            if metrics.finite(r["recall_at_k"]):
                top[key] = max(top.get(key, -1.0), r["recall_at_k"])
        # Brute's own latency in the same group: a setting no faster than it is said to be so (an
        # approximate method that reaches a recall only by costing more than the exact scan has lost).
        brute = [r["latency_us_mean"] for r in recs
                 if r.get("method") == "brute" and metrics.finite(r.get("latency_us_mean", math.nan))]
        brute_us = min(brute) if brute else None
        rows = []
        for key in sorted(best[metrics.RECALL_TARGETS[0]]):
            row = [key]
            for t in metrics.RECALL_TARGETS:
                b = best[t][key]
                if b is None:
                    row.append(f"not reached (best {fmt(top.get(key), 4)})")
                else:
                    cell = f"{fmt(b['latency_us_mean'])} µs, r={fmt(b['recall_at_k'], 4)}, {metrics.setting_label(b)}"
                    if brute_us is not None and key != "brute" and b["latency_us_mean"] >= brute_us:
                        cell += " — no faster than brute"
                    qps, threads = b.get("qps_all_threads"), b.get("threads")
                    if metrics.finite(qps, threads) and threads >= 1:  # batch throughput on every measured core
                        t = int(threads)
                        cell += f"; {fmt(qps)} qps on {t} thread{'s' if t != 1 else ''}"
                    row.append(cell)
            rows.append(row)
        kt = metrics.k_text(k)
        heads = ["method"] + [("exact (1.0)" if t >= 1 else f"recall@{kt} ≥ {t}") for t in metrics.RECALL_TARGETS]
        out.append(table(f"Best setting per method — {ds}, {qs} queries, k = {kt}", heads, rows,
                         "Fastest setting (mean single-query latency) reaching each recall@k target, with its batch "
                         "throughput on the largest measured thread count. \"Not reached\": no measured setting gets "
                         "there (the best recall it reached is given); \"no faster than brute\": it gets there only "
                         "at or above brute's latency in the same results."))
    return out


def tradeoff_table(fig):
    s = fig["series"]
    rows = [[lab, fmt(g), fmt(lat), fmt(sp), fmt(r1, 4), fmt(ex, 4), fmt(dr, 4)]
            for lab, g, lat, sp, r1, ex, dr in zip(s["labels"], s["group_size"], s["latency_us"], s["speedup"],
                                                   s["recall_at_1"], s["exact_nn_rate"], s["mean_dist_ratio"])]
    return table(f"Trade-off numbers — {fig['dataset']}, {fig['query_set']}",
                 ["setting", "joints/group", "latency µs", "speed-up ×", "recall@1", "exact-NN rate",
                  "mean dist ratio"], rows)


def scaling_table(fig):
    rows = []
    for field, panel in fig["series"].items():
        for label, d in sorted(panel.items()):
            ns = [n for n in d["n"] if n is not None]
            rows.append([field, label, f"{fmt(min(ns))}–{fmt(max(ns))}" if ns else "—", fmt(len(ns)),
                         fmt(d["exponent"])])
    return table(f"Growth exponents — {fig['dataset']}, {fig['query_set']}",
                 ["quantity", "configuration", "n range", "sizes", "exponent b"], rows,
                 "b from a least-squares fit of log y on log n; '—' when only one size was run.")


def handoff_note(summary):
    """How the summary's hand-offs were decided, in words (older summaries: shared)."""
    cfg = (summary or {}).get("config") or {}
    if cfg.get("handoff") == "in-loop":
        lat = cfg.get("latency_us") or {}
        charged = ", ".join(f"{m} {_number(v):.3g} µs" for m, v in lat.items() if isinstance(v, (int, float)))
        return (f"Hand-off in the loop: each method's own searches decide it, {cfg.get('characters', 1)} character(s) "
                f"sharing {_number(cfg.get('frame_budget_us')):.4g} µs per frame (latency charged: {charged}).")
    return "Hand-off shared: brute decides one hand-off that every method finishes from."


def transitions_table(summary):
    scores = transition_scores(summary)
    cols = ("n", "success_rate", "fell_rate", "latency_us_mean", "match_ratio_mean", "match_ratio_p95",
            "time_to_search_s_mean", "handoff_delay_frames_mean") + tuple(s["name"] + "_mean" for s in scores)
    ms = method_list(summary)
    cols = tuple(c for c in cols if c in ("n", "success_rate", "fell_rate", "latency_us_mean", "match_ratio_mean")
                 or any(c in m for m in ms))  # older summaries lack the in-loop columns
    rows = [[str(m["method"])] + [fmt(_number(m.get(c))) for c in cols] for m in ms]
    units = ", ".join(f"{s['name']} {s['unit']}" for s in scores if s["unit"])
    return table("Transition scores per method", ["method"] + list(cols), rows,
                 f"Means over all scenarios (latency in µs; {units}); match_ratio is the match distance over the "
                 "exact best match's; success uses the thresholds fixed in issue 12 (docs/transitions.md). "
                 + handoff_note(summary))


def transitions_kinds_table(summary):
    """Per scenario kind: how the simulation went (shared by every method: falls, rest) and each method's
    success rate. None when the summary has no per-kind breakdown (older result files)."""
    methods = method_list(summary)
    if not methods or not methods[0].get("by_kind"):
        return None
    kinds = list(methods[0]["by_kind"])
    sim = ("n", "fell_rate", "rest_detected_rate", "time_to_search_s_median_fallen", "assist_peak_n_max",
           "external_peak_bw_max", "external_oppose_ratio_mean", "external_work_j_mean", "assist_work_j_mean")
    sim = tuple(c for c in sim if any(c in (methods[0]["by_kind"][k] or {}) for k in kinds))
    rows = []
    for k in kinds:
        first = methods[0]["by_kind"][k]
        rows.append([k] + [fmt(_number(first.get(c))) for c in sim] +
                    [fmt(_number((m.get("by_kind") or {}).get(k, {}).get("success_rate"))) for m in methods])
    return table("Transitions per scenario kind", ["kind"] + list(sim) + [f"success {m['method']}" for m in methods],
                 rows, "fell_rate: balance lost before the hand-off; rest_detected_rate: of those, the share that came "
                 "to rest (kinetic energy < 1 J for 0.2 s) before the 3 s cap; the simulation columns are the first "
                 "method's (" + (method_list(summary)[0]["method"] if method_list(summary) else "") + "). "
                 + handoff_note(summary))


def transitions_deltas_table(summary):
    """Per method and score: mean Δ vs brute [95% interval] and wins/losses/ties. None without deltas."""
    methods = [m for m in method_list(summary) if m.get("delta_vs_brute")]
    if not methods:
        return None
    scores = transition_scores(summary)
    rows = []
    for m in methods:
        row = [str(m["method"])]
        # Scores, then the failure rate in percentage points (1 = failed per scenario).
        for score, scale in [(s["name"], 1.0) for s in scores] + [("failed", 100.0)]:
            d = (m["delta_vs_brute"] or {}).get(score) or {}
            mean, lo, hi = (scale * _number(d.get(k)) for k in ("mean", "ci95_lo", "ci95_hi"))
            row.append("—" if not math.isfinite(mean) else
                       f"{mean:+.3g} [{lo:+.3g}, {hi:+.3g}] {d.get('wins', 0)}/{d.get('losses', 0)}/{d.get('ties', 0)}")
        rows.append(row)
    return table("Δ against brute (mean [95% interval] wins/losses/ties)",
                 ["method"] + [s["name"] for s in scores] + ["failed (points)"], rows,
                 "Paired per scenario, same hand-off; " + fig_transitions.direction_note(scores) + " Ties: |Δ| < " +
                 ", ".join(f"{s['tie']:g}{(' ' + s['unit']) if s['unit'] else ''} ({s['label']})" for s in scores) +
                 ". 'failed': the gap in failure rate to brute in percentage points; a win is a scenario it passed "
                 "where brute failed, and an interval that holds 0 says a gap in success rate is within the "
                 "scenarios' luck.")


def failures_table(counts):
    rows = [[m, str(sum(d.values())), ", ".join(f"{r}: {n}" for r, n in sorted(d.items())) or "—"]
            for m, d in counts.items()]
    return table("Failed transitions by reason", ["method", "failed scenarios", "reasons"], rows,
                 "Kinds of failure reason (numbers replaced by #, text after ':' dropped); each scenario's full "
                 "reason is in summary.json.")


def failed_runs_table(records):
    rows = [[r.get("dataset"), r.get("query_set"), metrics.setting_label(r), str(r.get("error") or "—"),
             r["_file"].rsplit("/", 1)[-1]] for r in records]
    return table("Failed search runs", ["dataset", "query set", "setting", "error", "file"], rows,
                 "Runs the harness recorded as failed (crash or time budget); the sweep went on without them.")


def _flatten(d, prefix=""):
    for k in sorted(d):
        v = d[k]
        if k.startswith("_"):
            continue
        if isinstance(v, dict):
            yield from _flatten(v, f"{prefix}{k}.")
        elif isinstance(v, list):
            yield f"{prefix}{k}", ", ".join(map(str, v))
        else:
            yield f"{prefix}{k}", fmt(v)


def environment_tables(results):
    """The environment of the first run file (and of transitions), and a note when files differ."""
    out = []
    envs = list(results.environments)
    if results.transitions and isinstance(results.transitions.get("environment"), dict):
        envs.append({"_file": results.transitions_file, **results.transitions["environment"]})
    if envs:
        first = envs[0]
        distinct = {(e.get("cpu_model"), e.get("compiler"), e.get("git_commit")) for e in envs}
        caption = f"From {first['_file']}."
        if len(distinct) > 1:
            caption += (f" Note: the {len(envs)} result files come from {len(distinct)} different "
                        "(CPU, compiler, commit) combinations: " +
                        "; ".join(" / ".join(map(str, d)) for d in sorted(distinct, key=str)))
        out.append(table("Environment", ["field", "value"], list(_flatten(first)), caption))
    if results.datasets:
        rows = []
        for name, ds in sorted(results.datasets.items()):
            src = ds.get("sources_sha256")
            if isinstance(src, dict):
                src = "; ".join(f"{k}: {v}" for k, v in sorted(src.items()))
            elif isinstance(src, list):
                src = "; ".join(map(str, src))
            rows.append([name, fmt(_number(ds.get("n_base"))), fmt(_number(ds.get("dim"))),
                         str(ds.get("features_sha256") or "—"), str(src or "—")])
        out.append(table("Datasets", ["dataset", "n_base", "dim", "features_sha256", "sources_sha256"], rows))
    return out


def baseline_tables(current, baseline, baseline_root):
    rows, only_cur, only_base = metrics.compare_to_baseline(current, baseline)
    def x(v):
        return f"{v:.2f}×" if metrics.finite(v) else "—"

    detail = [[r["dataset"], r["query_set"], r["setting"], fmt(r["base"]), fmt(r["cur"]), x(r["ratio"]),
               r["verdict"], x(r["ratio_vs_brute"]), f"{fmt(r['recall_base'], 4)} → {fmt(r['recall_cur'], 4)}"]
              for r in rows]
    per = {}
    for r in rows:
        per.setdefault(r["setting"].split("(")[0], []).append(r)
    summary = []
    for m, rs in sorted(per.items()):
        v = [r["ratio"] for r in rs]
        summary.append([m, str(len(v)), x(metrics.geometric_mean(v)), x(min(v)), x(max(v)),
                        str(sum(r >= metrics.SAME_BAND for r in v)), str(sum(r <= 1 / metrics.SAME_BAND for r in v)),
                        x(metrics.geometric_mean([r["ratio_vs_brute"] for r in rs]))])
    cap = (f"Ratio = baseline latency / current latency (mean single-query µs): > 1 is faster now. "
           f"'same' = within ×{metrics.SAME_BAND}. 'vs brute' divides out brute force's own change in the same "
           "runs, which cancels load from other jobs on a shared machine (the raw ratio of two identical runs on "
           f"a busy 2-core machine can be off by 2×). Baseline: {baseline_root}. {only_cur} setting(s) only in "
           f"the current results, {only_base} only in the baseline.")
    return [table("Per method against the baseline", ["method", "settings", "geo-mean ratio", "min", "max",
                                                       "faster", "slower", "geo-mean vs brute"], summary, cap),
            table("Per setting against the baseline", ["dataset", "query set", "setting", "baseline µs",
                                                        "current µs", "ratio", "verdict", "vs brute", "recall@k"],
                  detail)]


def streams_table(records):
    """Every ok stream record: one row per (dataset, method, source, rate), with its cold baseline."""
    from .fig_streams import stream_rows
    rows = []
    for ds, k, label, src, rate, r in stream_rows(records):
        rows.append([ds, label, src, fmt(rate), fmt(r.get("n_query")), fmt(r.get("n_streams")),
                     fmt(r.get("latency_us_mean")), fmt(r.get("cold_latency_us_mean")), fmt(r.get("speedup_vs_cold")),
                     fmt(r.get("warm_fraction")), fmt(r.get("identical_to_cold")), fmt(r.get("step_m_median")),
                     fmt(r.get("kth_dist_m_median"))])
    return table("Streams: warm-started search against cold kdtree in the same run",
                 ["dataset", "method", "source", "rate (Hz)", "queries", "streams", "stream µs", "cold µs",
                  "speed-up", "warm fraction", "identical", "step median (m)", "k-th dist median (m)"], rows,
                 "Latencies are means of single-query calls (best of the run's alternating repeats); identical = "
                 "every id and distance bit equal to cold kdtree's.")


def load_vs_build_table(records):
    """Saved indexes: one row per (dataset, built index) with both a build and a load time."""
    rows = [[r["dataset"], r["label"], fmt(r["n_base"]), fmt(r["build_s"]), r["build_from"], fmt(r["load_s"]),
             fmt(r["speedup"]), fmt(r["file_bytes"] / 2 ** 20 if metrics.finite(r["file_bytes"]) else None)]
            for r in metrics.load_vs_build(records)]
    return table("Saved indexes: load time against build time",
                 ["dataset", "index", "base rows", "build s", "build time from", "load s", "build / load",
                  "file MiB"], rows,
                 "Medians over runs. 'built': a run in these results built the index; 'cache entry': the build "
                 "time the cache entry recorded when it was written. Load time includes reading the file and "
                 "checking the base's and the index state's checksums.")


def _times(measured, least):
    """'measured (×ratio)' against the minimum; the ratio left out where either side is missing or 0."""
    if not metrics.finite(measured):
        return "—"
    if metrics.finite(least) and least > 0:
        return f"{fmt(measured)} (×{fmt(measured / least, 2)})"
    return fmt(measured)


def roofline_tables(records):
    """One table per (dataset, query set, k) of records with a cost pass (cost_* fields): per setting its
    latency and cycles beside its nodes, bounds, exact distances and bytes read per query, each with its
    ratio to the oracle's minimum for the same queries (oracle_* fields). Empty when no record has them."""
    out = []
    plain = [r for r in records if not r.get("scale_of") and metrics.finite(r.get("cost_dists_mean"))]
    for (ds, qs, k), recs in sorted(metrics.group_by(plain, "dataset", "query_set", "k").items(),
                                    key=lambda kv: tuple(map(str, kv[0]))):
        seen, rows, least = set(), [], None
        for r in sorted(recs, key=lambda r: (r.get("latency_us_mean") or math.inf)):
            label = metrics.setting_label(r)
            if label in seen:      # one row per setting (a record per thread count repeats it)
                continue
            seen.add(label)
            if least is None and metrics.finite(r.get("oracle_dists_mean")):
                least = r
            o = r if metrics.finite(r.get("oracle_dists_mean")) else {}
            idx, base = r.get("cost_index_bytes_mean"), r.get("cost_base_bytes_mean")
            total = idx + base if metrics.finite(idx, base) else None
            o_total = (o["oracle_index_bytes_mean"] + o["oracle_base_bytes_mean"]
                       if metrics.finite(o.get("oracle_index_bytes_mean"), o.get("oracle_base_bytes_mean")) else None)
            rows.append([label, fmt(r.get("latency_us_mean")), fmt(r.get("cost_cycles_mean")),
                         fmt(r.get("cost_instructions_mean")), fmt(r.get("cost_cache_misses_mean")),
                         _times(r.get("cost_nodes_mean"), o.get("oracle_nodes_mean")),
                         _times(r.get("cost_bounds_mean"), o.get("oracle_bounds_mean")),
                         _times(r.get("cost_dists_mean"), o.get("oracle_dists_mean")),
                         _times(total / 1024 if total is not None else None,
                                o_total / 1024 if o_total is not None else None)])
        if least is not None:
            lt = least["oracle_index_bytes_mean"] + least["oracle_base_bytes_mean"]
            rows.append(["minimum (oracle)", "—", "—", "—", "—", fmt(least["oracle_nodes_mean"]),
                         fmt(least["oracle_bounds_mean"]), fmt(least["oracle_dists_mean"]), fmt(lt / 1024)])
        src = sorted({str(r.get("cost_cycles_source")) for r in recs if r.get("cost_cycles_source")})
        out.append(table(
            f"Roofline: measured cost against the minimum — {ds}, {qs} queries, k = {metrics.k_text(k)}",
            ["setting", "µs/query", "cycles", "instructions", "cache misses", "nodes", "bounds", "distances",
             "KiB read"], rows,
            "Per query, counted in a pass apart from the timed ones (at most 200 evenly spaced queries). "
            "Nodes: tree nodes, cells or buckets visited; bounds: lower bounds computed (node, cell or block "
            "bounds and per-point filter bounds); distances: exact distances; KiB read: distinct 64-byte "
            "lines of index and base read. ×: the ratio to the minimum, what the default kd-tree cannot avoid "
            "even knowing the true k-th distance r in advance (nodes whose box lies within r, the points whose "
            "17-coordinate bound lies within r, their lines; docs/search.md, \"Cost counters\"). Cycles: "
            f"{', '.join(src) or 'not measured'} (perf = core cycles, rdtsc = reference cycles). "
            "Methods without the counters show —."))
    return out


# p-stable LSH's promise on every query set: recall@k >= 0.9 while re-ranking at most 10% of the base.
LSH_RECALL, LSH_SHARE = 0.9, 0.10


def lsh_defaults_table(records):
    """One row per (dataset, query set, k) with a run of `lsh` at its defaults (config spec "lsh", query
    "default"): its recall, the share of the base it re-ranked, its latency beside brute's, and a
    verdict. Where the defaults miss recall 0.9 within 10% of the base, the verdict says whether any
    measured lsh setting of the same group got there, and whether LSH was faster than brute at all.
    None when no such run is in the records."""
    plain = [r for r in records if not r.get("scale_of")]
    rows = []
    for (ds, qs, k), recs in sorted(metrics.group_by(plain, "dataset", "query_set", "k").items(),
                                    key=lambda kv: tuple(map(str, kv[0]))):
        lsh = [r for r in recs if r.get("method") == "lsh" and metrics.finite(r.get("recall_at_k"))
               and metrics.finite(r.get("candidates_mean")) and (r.get("n_base") or 0) > 0]
        # Latencies are single-query whatever the batch thread count; one record per thread count.
        default = sorted((r for r in lsh if r.get("config_spec") == "lsh" and r.get("query_label") == "default"),
                         key=lambda r: r.get("threads") or 1)
        if not default:
            continue
        d = default[0]
        share = d["candidates_mean"] / d["n_base"]
        brute = [r["latency_us_mean"] for r in recs
                 if r.get("method") == "brute" and metrics.finite(r.get("latency_us_mean"))]
        brute_us = min(brute) if brute else None

        def speed(r):
            if brute_us is None:
                return "no brute in this run"
            ratio = brute_us / r["latency_us_mean"] if r["latency_us_mean"] > 0 else math.inf
            return f"{fmt(ratio, 2)}× faster than brute" if ratio > 1 else "no faster than brute"

        if d["recall_at_k"] >= LSH_RECALL and share <= LSH_SHARE:
            verdict = f"met; {speed(d)}"
        else:
            within = [r for r in lsh if r["candidates_mean"] / r["n_base"] <= LSH_SHARE]
            good = [r for r in within if r["recall_at_k"] >= LSH_RECALL]
            if good:
                b = min(good, key=lambda r: r["latency_us_mean"])
                verdict = f"missed at the defaults; {b['spec']} reaches r={fmt(b['recall_at_k'], 3)} ({speed(b)})"
            else:
                top = max(within, key=lambda r: r["recall_at_k"]) if within else d
                verdict = (f"missed: no measured lsh setting reaches {LSH_RECALL} within "
                           f"{fmt(100 * LSH_SHARE)}% of the base (best r={fmt(top['recall_at_k'], 3)}, "
                           f"{speed(top)})")
        rows.append([f"{ds}, {qs}", metrics.k_text(k), fmt(d["recall_at_k"], 3), f"{fmt(100 * share, 3)}%",
                     fmt(d["latency_us_mean"]), fmt(brute_us), verdict])
    if not rows:
        return None
    return table("p-stable LSH at its defaults: recall 0.9 within 10% of the base?",
                 ["query set", "k", "recall@k", "base re-ranked", "lsh µs", "brute µs", "verdict"], rows,
                 "`lsh` as users run it (w=auto, probes=auto, rerank=0.1: each query probes until it has "
                 "re-ranked at most 10% of the base). \"Missed: no measured lsh setting reaches it\" covers "
                 "only the settings in this run; docs/benchmarks.md ('Hard query sets') lists the wider sweep. "
                 "Latencies are single-query means on one thread, brute's from the same run.")


def transitions_seeds_table(stats):
    """From fig_transitions.seed_stability_stats: per method its success over the seeds, its most common rank
    and tier against brute, and in how many seeds each holds."""
    n = len(stats["seeds"])
    rows = []
    for m in stats["methods"]:
        p = stats["per_method"][m]
        vals = [v for v in p["success"] if math.isfinite(v)]
        succ = (f"{100 * sum(vals) / len(vals):.1f}% ({100 * min(vals):.1f}–{100 * max(vals):.1f})" if vals else "—")
        g = p.get("pooled_failed_gap")
        pooled = "—" if not g else f"{100 * g[0]:+.2f} [{100 * g[1]:+.2f}, {100 * g[2]:+.2f}]"
        rows.append([m, succ, f"{p['modal_rank']} in {p['modal_rank_seeds']}/{n}",
                     f"{p['modal_tier']} in {p['modal_tier_seeds']}/{n}", pooled])
    return table("Ranking across scenario seeds",
                 ["method", "success: mean (min–max)", "rank by success (most common)", "vs brute on failures",
                  "pooled failure gap (points)"],
                 rows,
                 f"Ranks by success rate per seed, equal rates sharing a rank; the whole ranking is the most common "
                 f"one in {stats['modal_ranking_seeds']} of {n} seeds. 'vs brute': worse or better when the paired "
                 f"95% interval on the failure-rate gap excludes 0, else tied. Pooled: the gap to brute over the "
                 f"{stats.get('pooled_scenarios', 0)} distinct scenarios of all seeds (each once), mean [paired "
                 f"bootstrap 95% interval]; an interval that excludes 0 tells the method from brute where one seed "
                 f"cannot.")


def transitions_databases_table(fig):
    """From fig_transitions.database_comparison: per method its success rate and search latency on each
    database variant, the success's change against the first (smallest) variant in points."""
    variants = fig["variants"]
    methods = fig_transitions._variant_methods(variants)
    base = {m["method"]: m for m in method_list(variants[0]["doc"])}
    rows = []
    for name in methods:
        row = [name]
        b = _number(base.get(name, {}).get("success_rate"))
        for i, v in enumerate(variants):
            m = {x["method"]: x for x in method_list(v["doc"])}.get(name, {})
            s, lat = _number(m.get("success_rate")), _number(m.get("latency_us_mean"))
            cell = "—" if not math.isfinite(s) else f"{100 * s:.1f}%"
            if i > 0 and math.isfinite(s) and math.isfinite(b):
                cell += f" ({100 * (s - b):+.1f})"
            cell += "" if not math.isfinite(lat) else f", {lat:,.0f} µs"
            row.append(cell)
        rows.append(row)
    lying = []
    for v in variants:
        med, n = fig_transitions._lying_nearest(v["doc"])
        lying.append("—" if not math.isfinite(med) else f"{med:.3f} (n={n})")
    rows.append(["fallen hand-off → nearest frame, median"] + lying)
    return table("Transitions by database",
                 ["method"] + [v["label"] for v in variants], rows,
                 "Success rate (its change from the first column, in points) and mean search latency per method. "
                 "The last row: the median distance from a fallen body's hand-off pose to its nearest frame "
                 "(brute's records), what a database's lying poses are worth.")
