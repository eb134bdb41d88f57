"""Builds the report: reads a results folder, draws every figure, writes index.html, report.md and
figures.json (the series behind every figure) into the output folder. Returns the document and figures.

Nothing is invented: a section whose input is absent says "not run: ..." and names what was missing.
"""

from __future__ import annotations

import json
import math
import os

from . import (answer, durable, fig_accuracy, fig_filmstrip, fig_qps, fig_pushes, fig_saved, fig_scaling, fig_stepping, fig_streams,
               fig_tradeoff, fig_transitions, interactive, metrics, motion_matching, tables, transition_answer)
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


# What runs each section's input, for the one line that names the sections not run.
RUN_BY_SECTION = {
    "accuracy": "make bench", "best": "make bench", "qps": "make bench", "tradeoff": "make bench",
    "scaling": "make scaling", "streams": "make streams", "motion-matching": "make motion-matching",
    "saved": "posebench run --index-cache DIR, twice", "transitions": "make bench",
    "pictures": "make bench (posebench transitions --traces N)", "pushes": "make pushes",
}


def _fig_block(f):
    return {"type": "figure", "file": f["file"], "title": f["title"], "caption": f["caption"]}


def _tab_block(t):
    return {"type": "table", **t}


def _missing(text):
    return {"type": "missing", "text": f"not run: {text}"}


class _Report:
    """What the section builders share: the results, where the pictures go, and what the report gathers
    as it goes (sections in order, every figure drawn, every "not run" note)."""

    def __init__(self, res, out_dir, log):
        self.res, self.out_dir, self.log = res, out_dir, log
        self.ok = res.ok_records()
        self.summary = res.transitions
        self.styles = Styles(series_order(res))
        self.figures, self.sections, self.not_run = [], [], list(res.missing)
        self.collapsed, self.collapsed_notes = [], set()  # sections with nothing but "not run" notes
        self.answer = None   # the first screen's content (figures.json "answer")
        # The transitions result a user can act on, pooled over the inputs' ladder and load runs.
        self.transition_answer = transition_answer.answer(res.transitions_sweep)

    def transition_sentences(self):
        """The pooled sentences when the inputs hold ladder or load runs, else those a summary.json's
        "answer" object carries (reports/answer.py)."""
        if self.transition_answer:
            return list(self.transition_answer["sentences"])
        return answer.transitions_sentences(self.summary)

    def add(self, sec_id, title, blocks):
        self.sections.append({"id": sec_id, "title": title, "blocks": blocks})

    def missing(self, note):
        """A "not run" block for `note`, recorded among the not-run notes."""
        self.not_run.append(note)
        return _missing(note)


def _clear_out_dir(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    durable.remove_stale_temporaries(out_dir)  # left by a killed build
    # index.html is written last and marks a finished build: a build killed half-way leaves no page
    # that points at pictures of another build.
    for name in os.listdir(out_dir):      # stale pictures of an earlier build would be misleading
        if (name.endswith((".png", ".gif")) and not name.startswith("screenshot")) or \
                name in ("index.html", "report.md", "figures.json", interactive.FILE):
            os.remove(os.path.join(out_dir, name))


def _accuracy_sections(r):
    """Accuracy vs latency, the best setting per recall target, LSH at its defaults."""
    r.log("report: QPS vs recall figures")
    qps = fig_qps.qps_figures(r.ok, r.out_dir, r.styles)
    r.figures += qps
    r.add("qps", "QPS vs recall (the ann-benchmarks view)",
          [_fig_block(f) for f in qps] or [_missing("search runs (no ok search records)")])
    r.log("report: accuracy figures")
    acc = fig_accuracy.accuracy_figures(r.ok, r.out_dir, r.styles)
    r.figures += acc
    blocks = [_fig_block(f) for f in acc] or [_missing("search runs (no ok search records)")]
    r.add("accuracy", "Accuracy vs latency", blocks)
    best = tables.best_at_recall_tables(r.ok)
    r.add("best", "Best setting per method at recall targets",
          [_tab_block(t) for t in best] or [_missing("search runs (no ok search records)")])
    lsh = tables.lsh_defaults_table(r.ok)
    if lsh is not None:
        r.add("lsh", "p-stable LSH at its defaults", [_tab_block(lsh)])
    roof = tables.roofline_tables(r.ok)  # records from before the cost pass have none: no section
    if roof:
        r.add("roofline", "Roofline: where each query's work goes, beside the minimum", [_tab_block(t) for t in roof])


def _tradeoff_section(r):
    """The seed's trade-off."""
    r.log("report: trade-off figures")
    trade, notes = fig_tradeoff.tradeoff_figures(r.ok, r.out_dir)
    r.figures += trade
    blocks = []
    for f in trade:
        blocks += [_fig_block(f), _tab_block(tables.tradeoff_table(f))]
    blocks += [_missing(n) for n in notes]
    r.not_run += notes
    r.add("tradeoff", "The seed's trade-off: decoupled and paired-joint search vs exact kd-tree", blocks)


def _scaling_section(r):
    r.log("report: scaling figures")
    scal = fig_scaling.scaling_figures(r.ok, r.out_dir, r.styles)
    r.figures += scal
    blocks = []
    for f in scal:
        blocks += [_fig_block(f), _tab_block(tables.scaling_table(f))]
    if not scal:
        blocks.append(r.missing("scaling (no search records with scale_of)"))
    r.add("scaling", "Scaling with database size", blocks)


def _streams_section(r):
    r.log("report: stream figures")
    stream_ok = [x for x in r.res.streams if x.get("status", "ok") == "ok"]
    sfig = fig_streams.stream_figures(stream_ok, r.out_dir, r.styles)
    r.figures += sfig
    blocks = [_fig_block(f) for f in sfig]
    if stream_ok:
        blocks.append(_tab_block(tables.streams_table(stream_ok)))
    else:
        blocks.append(r.missing("streams (no ok stream records; `make streams`)"))
    r.add("streams", "Streams: warm-started exact search against frame rate", blocks)


def _motion_matching_section(r):
    """The second workload: our exact methods against the searches games ship, cold and as streams."""
    names = motion_matching.mm_datasets(r.res)
    if not names:
        r.add("motion-matching", "Motion matching: ours against the searches games ship",
              [r.missing("motion matching (no motion-matching dataset in these results; `make motion-matching`)")])
        return
    r.log("report: motion-matching figures")
    streams = [x for x in r.res.streams if x.get("status", "ok") == "ok" and x.get("dataset") in names]
    blocks = []
    for ds in names:
        said = motion_matching.sentences(r.ok, streams, ds)
        if said:
            blocks.append({"type": "text", "text": " ".join(said)})
        fig = motion_matching.frontier_figure(r.ok, ds, r.out_dir, r.styles)
        if fig:
            r.figures.append(fig)
            blocks += [_fig_block(fig), _tab_block(motion_matching.standing_table(r.ok, ds))]
        sfig = motion_matching.stream_interval_figure(streams, ds, r.out_dir, r.styles)
        if sfig:
            r.figures.append(sfig)
            blocks.append(_fig_block(sfig))
    if streams:
        blocks.append(_tab_block(motion_matching.stream_table(streams, names)))
    r.add("motion-matching", "Motion matching: ours against the searches games ship", blocks)


def _saved_section(r):
    """Saved indexes: load time against build time."""
    r.log("report: saved-index figures")
    saved = fig_saved.saved_index_figures(r.ok, r.out_dir, r.styles)
    r.figures += saved
    blocks = [_fig_block(f) for f in saved]
    if saved:
        blocks.append(_tab_block(tables.load_vs_build_table(r.ok)))
    else:
        blocks.append(r.missing("saved indexes (no record loaded from an index cache with a known build time; "
                                "`posebench run --index-cache DIR` twice)"))
    r.add("saved", "Saved indexes: load time against build time", blocks)


def _transitions_section(r):
    res, out_dir, styles, summary, figures, not_run = r.res, r.out_dir, r.styles, r.summary, r.figures, r.not_run
    log = r.log
    blocks = []
    # The result a user can act on first: pooled over the inputs' ladder and load runs, or as a summary carries it.
    blocks += [{"type": "sentence", "text": t} for t in r.transition_sentences()]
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
        databases = fig_transitions.database_comparison(res.transitions_sweep, out_dir)
        if databases is not None:
            table = tables.transitions_databases_table(databases)
            blocks += [{"type": "sentence", "text": t} for t in fig_transitions.database_sentences(databases["variants"])]
            databases.pop("variants")  # the table's input (whole summaries); the figure's numbers are its series
            figures.append(databases)
            blocks += [_fig_block(databases), _tab_block(table)]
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
    r.add("transitions", "Transition quality vs search latency", blocks)


def _pushes_section(r):
    """The push benchmark: the answer in sentences, the figure, the standing limits and the walks by phase."""
    doc = r.res.pushes
    if doc is None:
        note = next((m for m in r.res.missing if m.startswith("pushes")),
                    "pushes (pushes.json unreadable; see skipped input)")
        if note not in r.not_run:
            r.not_run.append(note)
        r.add("pushes", "Pushes: what balance and stepping hold", [_missing(note)])
        return
    r.log("report: push benchmark")
    blocks = [{"type": "sentence", "text": t} for t in fig_pushes.sentences(doc)]
    fig = fig_pushes.pushes_figure(doc, r.out_dir)
    r.figures.append(fig)
    blocks += [_fig_block(fig), _tab_block(fig_pushes.limits_table(doc))]
    blocks.append({"type": "text", "text": fig_pushes.provenance(doc, r.res.pushes_file)})
    if doc.get("walking"):
        blocks.append(_tab_block(fig_pushes.walking_table(doc)))
    base = fig_pushes.baseline_table(doc)
    if base is not None:
        blocks.append(_tab_block(base))
    r.add("pushes", "Pushes: what balance and stepping hold", blocks)


def _pictures_section(r):
    blocks = []
    if r.res.traces:
        r.log("report: transition pictures")
        pics, notes = fig_filmstrip.transition_pictures(r.res.traces, r.summary, r.out_dir)
        steps, step_notes = fig_stepping.stepping_pictures(r.res.traces, r.out_dir)
        pics, notes = pics + steps, notes + step_notes
        r.figures += pics
        blocks += [_fig_block(f) for f in pics] + [_missing(n) for n in notes if "not drawn" in n]
        blocks += [{"type": "text", "text": n} for n in notes if "not drawn" not in n]
    else:
        note = next((m for m in r.res.missing if m.startswith("transition traces")),
                    "transition traces (every trace file was skipped; see skipped input)")
        if note not in r.not_run:
            r.not_run.append(note)
        blocks.append(_missing(note))
    r.add("pictures", "Pictures of transitions", blocks)


def _baseline_section(r, base):
    if base is not None:
        bt = tables.baseline_tables(r.ok, base.ok_records(), base.root)
        r.add("baseline", "Against the baseline: what got faster or slower", [_tab_block(t) for t in bt])


def _failures_sections(r):
    """Failed runs and skipped input, then the environment. Returns the failed records."""
    res = r.res
    failed = res.failed_records() + [x for x in res.streams if x.get("status", "ok") != "ok"]
    blocks = [_tab_block(tables.failed_runs_table(failed))] if failed else [
        {"type": "text", "text": "No failed runs."}]
    if res.skipped:
        blocks.append({"type": "text", "text": "Skipped input (named so nothing disappears silently):"})
        blocks.append({"type": "list", "items": res.skipped})
    r.add("failures", "Failed runs and skipped input", blocks)
    env = tables.environment_tables(res)
    r.add("environment", "Environment and datasets", [_tab_block(t) for t in env] or [
        _missing("environment (no result file carried one)")])
    return failed


def _summary_section(r, failed, no_plotly):
    """The first section: what was read, how to read it, the interactive page, what was not run."""
    res = r.res
    intro = [{"type": "text", "text": (
        f"Results folder: {res.root} — {len(res.run_files)} run file(s), {len(r.ok)} ok and {len(failed)} failed "
        f"search record(s), datasets: {', '.join(sorted({str(x['dataset']) for x in res.records})) or 'none'}; "
        f"transitions: {'yes' if r.summary else 'no'}; traces: {len(res.traces)}; "
        f"pushes: {'yes' if res.pushes is not None else 'no'}.")}]
    intro.append({"type": "text", "text": (
        "How to read: latency is the mean single-query search time in µs (log axes); recall@k is "
        "tie-tolerant (a neighbour counts if it is within the true k-th distance plus a small tolerance); "
        "distance ratio is returned over true neighbour distance (1 = exact). Lines join each method's Pareto "
        "frontier over its settings; peers (other libraries) are dashed. figures.json beside this page holds "
        "the numbers behind every figure.")})
    if no_plotly:
        r.not_run.append(no_plotly)
    else:
        intro.append({"type": "link", "href": interactive.FILE, "text": (
            "Interactive charts (hover for every number, choose the axes, toggle methods; works offline): "),
            "label": interactive.FILE})
    partial = [n for n in r.not_run if n not in r.collapsed_notes]
    if partial:
        intro += [{"type": "text", "text": "Parts not run within the sections above:"},
                  {"type": "list", "items": [f"not run: {n}" for n in partial]}]
    r.sections.insert(0, {"id": "summary", "title": "Summary", "blocks": intro})


def _collapse_not_run(r):
    """Sections holding nothing but "not run" notes leave the page (and its table of contents); the answer
    section names them in one line with what runs each."""
    kept = []
    for sec in r.sections:
        if sec["blocks"] and all(b["type"] == "missing" for b in sec["blocks"]):
            r.collapsed.append({"id": sec["id"], "title": sec["title"],
                                "run": RUN_BY_SECTION.get(sec["id"], "see docs/report.md"),
                                "notes": [b["text"] for b in sec["blocks"]]})
            r.collapsed_notes.update(b["text"][len("not run: "):] for b in sec["blocks"])
        else:
            kept.append(sec)
    r.sections = kept


def _answer_section(r):
    """The first screen: the answer tables, the transitions sentences, and the one not-run line."""
    tables = answer.answer_tables(r.ok)
    sentences = r.transition_sentences()
    r.answer = {"tables": [{"dataset": t["dataset"], "k": t["k"], "title": t["title"], "rows": t["rows_info"]}
                           for t in tables], "transitions_sentences": sentences}
    blocks = [{"type": "table", **{k: v for k, v in t.items() if k not in ("rows_info", "dataset", "k")}}
              for t in tables]
    if not blocks:
        blocks.append({"type": "text", "text": "No ok search records: nothing to choose from yet (`make bench`)."})
    else:
        blocks.append({"type": "text", "text": answer.ANSWER_NOTE})
    blocks += [{"type": "sentence", "text": t} for t in sentences]
    if r.collapsed:   # first, so the first screen says what is not there
        blocks.insert(0, {"type": "notrun", "items": [{"title": c["title"], "run": c["run"], "notes": c["notes"]}
                                                      for c in r.collapsed]})
    r.sections.insert(0, {"id": "answer", "title": "Which method: the answer per query set", "lead": True,
                          "blocks": blocks})


def _write(r, doc, no_plotly):
    """figures.json, report.md, the interactive page, and index.html last. Returns the interactive page's
    result (None without plotly)."""
    durable.write_text(os.path.join(r.out_dir, "figures.json"), json.dumps(
        _json_safe({"figures": r.figures, "not_run": r.not_run, "answer": r.answer,
                    "collapsed": r.collapsed}), indent=1, default=str, allow_nan=False))
    durable.write_text(os.path.join(r.out_dir, "report.md"), render_markdown(doc))
    inter = None
    if not no_plotly:
        r.log("report: interactive page")
        inter = interactive.write_interactive(r.res, r.out_dir, doc["generated"])
    durable.write_text(os.path.join(r.out_dir, "index.html"), render_html(doc))
    return inter


def build_report(results_dir, out_dir: str, baseline_dir: str | None = None, log=print):
    """Reads `results_dir` (a folder, or a list of folders read as one) and `baseline_dir`, writes the
    report into `out_dir` (created).
    Returns {"doc": document, "figures": [FigureInfo], "not_run": [text], "results": Results}."""
    res = load_many([results_dir] if isinstance(results_dir, str) else list(results_dir))
    base = load_results(baseline_dir) if baseline_dir else None
    _clear_out_dir(out_dir)
    r = _Report(res, out_dir, log)
    for section in (_accuracy_sections, _tradeoff_section, _scaling_section, _streams_section,
                    _motion_matching_section, _saved_section,
                    _transitions_section, _pushes_section, _pictures_section):
        section(r)
    _baseline_section(r, base)
    failed = _failures_sections(r)
    no_plotly = interactive.unavailable()
    _collapse_not_run(r)
    _summary_section(r, failed, no_plotly)
    _answer_section(r)
    commit = next((e.get("git_commit") for e in res.environments if e.get("git_commit")), None)
    doc = {"title": "posebench report",
           "generated": f"Built by `python -m reports` from {res.root}" + (f" (commit {commit})" if commit else "")
           + (f", baseline {base.root}" if base else "") + ".",
           "sections": r.sections}
    inter = _write(r, doc, no_plotly)
    return {"doc": doc, "figures": r.figures, "not_run": r.not_run, "results": res, "interactive": inter,
            "answer": r.answer, "collapsed": r.collapsed}


__all__ = ["build_report", "Results"]
