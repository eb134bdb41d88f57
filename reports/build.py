"""Builds the report: reads a results folder, draws every figure, writes index.html, report.md and
figures.json (the series behind every figure) into the output folder. Returns the document and figures.

Nothing is invented: a section whose input is absent says "not run: ..." and names what was missing.
"""

from __future__ import annotations

import json
import math
import os

from . import (durable, fig_accuracy, fig_filmstrip, fig_saved, fig_scaling, fig_streams, fig_tradeoff,
               fig_transitions, interactive, metrics, tables)
from .load import Results, load_many, load_results  # noqa: F401
from .plotting import Styles, series_order
from .writers import render_html, render_markdown


def _json_safe(x):
    """NaN/inf -> None everywhere (figures.json must stay strict JSON); tuples -> lists."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def _fig_block(f):
    return {"type": "figure", "file": f["file"], "title": f["title"], "caption": f["caption"]}


def _tab_block(t):
    return {"type": "table", **t}


def _missing(text):
    return {"type": "missing", "text": f"not run: {text}"}


def build_report(results_dir, out_dir: str, baseline_dir: str | None = None, log=print):
    """Reads `results_dir` (a folder, or a list of folders read as one) and `baseline_dir`, writes the
    report into `out_dir` (created).
    Returns {"doc": document, "figures": [FigureInfo], "not_run": [text], "results": Results}."""
    res = load_many([results_dir] if isinstance(results_dir, str) else list(results_dir))
    base = load_results(baseline_dir) if baseline_dir else None
    os.makedirs(out_dir, exist_ok=True)
    durable.remove_stale_temporaries(out_dir)  # left by a killed build
    # index.html is written last and marks a finished build: a build killed half-way leaves no page
    # that points at pictures of another build.
    for name in os.listdir(out_dir):      # stale pictures of an earlier build would be misleading
        if (name.endswith((".png", ".gif")) and not name.startswith("screenshot")) or \
                name in ("index.html", "report.md", "figures.json", interactive.FILE):
            os.remove(os.path.join(out_dir, name))
    ok = res.ok_records()
    summary = res.transitions
    styles = Styles(series_order(res))
    figures, sections, not_run = [], [], list(res.missing)

    def add(sec_id, title, blocks):
        sections.append({"id": sec_id, "title": title, "blocks": blocks})

    # Accuracy vs latency.
    log("report: accuracy figures")
    acc = fig_accuracy.accuracy_figures(ok, out_dir, styles)
    figures += acc
    blocks = [_fig_block(f) for f in acc] or [_missing("search runs (no ok search records)")]
    add("accuracy", "Accuracy vs latency", blocks)
    best = tables.best_at_recall_tables(ok)
    add("best", "Best setting per method at recall targets",
        [_tab_block(t) for t in best] or [_missing("search runs (no ok search records)")])
    lsh = tables.lsh_defaults_table(ok)
    if lsh is not None:
        add("lsh", "p-stable LSH at its defaults", [_tab_block(lsh)])

    # The seed's trade-off.
    log("report: trade-off figures")
    trade, notes = fig_tradeoff.tradeoff_figures(ok, out_dir)
    figures += trade
    blocks = []
    for f in trade:
        blocks += [_fig_block(f), _tab_block(tables.tradeoff_table(f))]
    blocks += [_missing(n) for n in notes]
    not_run += notes
    add("tradeoff", "The seed's trade-off: decoupled and paired-joint search vs exact kd-tree", blocks)

    # Scaling.
    log("report: scaling figures")
    scal = fig_scaling.scaling_figures(ok, out_dir, styles)
    figures += scal
    blocks = []
    for f in scal:
        blocks += [_fig_block(f), _tab_block(tables.scaling_table(f))]
    if not scal:
        note = "scaling (no search records with scale_of)"
        not_run.append(note)
        blocks.append(_missing(note))
    add("scaling", "Scaling with database size", blocks)

    # Streams.
    log("report: stream figures")
    stream_ok = [r for r in res.streams if r.get("status", "ok") == "ok"]
    sfig = fig_streams.stream_figures(stream_ok, out_dir, styles)
    figures += sfig
    blocks = [_fig_block(f) for f in sfig]
    if stream_ok:
        blocks.append(_tab_block(tables.streams_table(stream_ok)))
    else:
        note = "streams (no ok stream records; `make streams`)"
        not_run.append(note)
        blocks.append(_missing(note))
    add("streams", "Streams: warm-started exact search against frame rate", blocks)

    # Saved indexes: load time against build time.
    log("report: saved-index figures")
    saved = fig_saved.saved_index_figures(ok, out_dir, styles)
    figures += saved
    blocks = [_fig_block(f) for f in saved]
    if saved:
        blocks.append(_tab_block(tables.load_vs_build_table(ok)))
    else:
        note = ("saved indexes (no record loaded from an index cache with a known build time; "
                "`posebench run --index-cache DIR` twice)")
        not_run.append(note)
        blocks.append(_missing(note))
    add("saved", "Saved indexes: load time against build time", blocks)

    # Transitions.
    blocks = []
    if summary is not None and (summary.get("methods") or summary.get("scenarios")):
        log("report: transition figures")
        tq = [fig_transitions.quality_vs_latency(summary, out_dir, styles),
              fig_transitions.distributions(summary, out_dir)]
        figures += tq
        blocks += [_fig_block(tq[0]), _tab_block(tables.transitions_table(summary))]
        kinds = tables.transitions_kinds_table(summary)
        if kinds is not None:
            blocks.append(_tab_block(kinds))
        blocks += [_fig_block(tq[1]), _tab_block(tables.failures_table(fig_transitions.failure_counts(summary)))]
        deltas = fig_transitions.deltas_vs_brute(summary, out_dir)
        if deltas is not None:
            figures.append(deltas)
            blocks += [_fig_block(deltas), _tab_block(tables.transitions_deltas_table(summary))]
        ladder = fig_transitions.rank_ladder(summary, out_dir)
        if ladder is not None:
            figures.append(ladder)
            blocks.append(_fig_block(ladder))
        sweep = fig_transitions.keyframe_sweep(res.transitions_sweep, out_dir)
        if sweep is not None:
            figures.append(sweep)
            blocks.append(_fig_block(sweep))
        budget = fig_transitions.budget_curve(res.transitions_sweep, out_dir)
        if budget is not None:
            figures.append(budget)
            blocks.append(_fig_block(budget))
        seeds = fig_transitions.seed_stability(res.transitions_sweep, out_dir)
        if seeds is not None:
            stats = seeds.pop("stats")  # the table's input; the figure's own numbers are its series
            figures.append(seeds)
            blocks += [_fig_block(seeds), _tab_block(tables.transitions_seeds_table(stats))]
    else:
        note = ("transitions (no summary.json with methods)" if summary is not None else
                next((m for m in res.missing if m.startswith("transitions")),
                     "transitions (summary.json unreadable; see skipped input)"))
        if note not in not_run:
            not_run.append(note)
        blocks.append(_missing(note))
    add("transitions", "Transition quality vs search latency", blocks)

    blocks = []
    if res.traces:
        log("report: transition pictures")
        pics, notes = fig_filmstrip.transition_pictures(res.traces, summary, out_dir)
        figures += pics
        blocks += [_fig_block(f) for f in pics] + [_missing(n) for n in notes if "not drawn" in n]
        blocks += [{"type": "text", "text": n} for n in notes if "not drawn" not in n]
    else:
        note = next((m for m in res.missing if m.startswith("transition traces")),
                    "transition traces (every trace file was skipped; see skipped input)")
        if note not in not_run:
            not_run.append(note)
        blocks.append(_missing(note))
    add("pictures", "Pictures of transitions", blocks)

    # Baseline.
    if base is not None:
        bt = tables.baseline_tables(ok, base.ok_records(), base.root)
        add("baseline", "Against the baseline: what got faster or slower", [_tab_block(t) for t in bt])

    # Failed runs, skipped files, environment.
    failed = res.failed_records() + [r for r in res.streams if r.get("status", "ok") != "ok"]
    blocks = [_tab_block(tables.failed_runs_table(failed))] if failed else [
        {"type": "text", "text": "No failed runs."}]
    if res.skipped:
        blocks.append({"type": "text", "text": "Skipped input (named so nothing disappears silently):"})
        blocks.append({"type": "list", "items": res.skipped})
    add("failures", "Failed runs and skipped input", blocks)
    env = tables.environment_tables(res)
    add("environment", "Environment and datasets", [_tab_block(t) for t in env] or [
        _missing("environment (no result file carried one)")])

    intro = [{"type": "text", "text": (
        f"Results folder: {res.root} — {len(res.run_files)} run file(s), {len(ok)} ok and {len(failed)} failed "
        f"search record(s), datasets: {', '.join(sorted({str(r['dataset']) for r in res.records})) or 'none'}; "
        f"transitions: {'yes' if summary else 'no'}; traces: {len(res.traces)}.")}]
    intro.append({"type": "text", "text": (
        "How to read: latency is the mean single-query search time in µs (log axes); recall@k is "
        "tie-tolerant (a neighbour counts if it is within the true k-th distance plus a small tolerance); "
        "distance ratio is returned over true neighbour distance (1 = exact). Lines join each method's Pareto "
        "frontier over its settings; peers (other libraries) are dashed. figures.json beside this page holds "
        "the numbers behind every figure.")})
    no_plotly = interactive.unavailable()
    if no_plotly:
        not_run.append(no_plotly)
    else:
        intro.append({"type": "link", "href": interactive.FILE, "text": (
            "Interactive charts (hover for every number, choose the axes, toggle methods; works offline): "),
            "label": interactive.FILE})
    if not_run:
        intro += [{"type": "text", "text": "Not run (these parts of the report are empty):"},
                  {"type": "list", "items": [f"not run: {n}" for n in not_run]}]
    sections.insert(0, {"id": "summary", "title": "Summary", "blocks": intro})

    commit = next((e.get("git_commit") for e in res.environments if e.get("git_commit")), None)
    doc = {"title": "posebench report",
           "generated": f"Built by `python -m reports` from {res.root}" + (f" (commit {commit})" if commit else "")
           + (f", baseline {base.root}" if base else "") + ".",
           "sections": sections}
    durable.write_text(os.path.join(out_dir, "figures.json"), json.dumps(
        _json_safe({"figures": figures, "not_run": not_run}), indent=1, default=str, allow_nan=False))
    durable.write_text(os.path.join(out_dir, "report.md"), render_markdown(doc))
    inter = None
    if not no_plotly:
        log("report: interactive page")
        inter = interactive.write_interactive(res, out_dir, doc["generated"])
    durable.write_text(os.path.join(out_dir, "index.html"), render_html(doc))
    return {"doc": doc, "figures": figures, "not_run": not_run, "results": res, "interactive": inter}


__all__ = ["build_report", "Results"]
