"""Reading posebench result folders.

Contract (team notes, schema_version 1): readers ignore fields they do not know; a file whose
schema_version is not 1 is a hard error (SchemaError naming the file). A file that is not valid JSON, or a
record without the fields the report needs, is skipped and named in ``Results.skipped`` so the report can
say so (a batch job reports and skips a bad item rather than crashing).

Units as written by the harness: latency in microseconds, build time in seconds, index size in bytes,
distances in the pose-feature space (metres), transition residuals and skate in centimetres.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

from . import SCHEMA_VERSION


class SchemaError(RuntimeError):
    """A result file from an unknown schema version (or of the wrong kind where a kind is required)."""


class ResultsError(RuntimeError):
    """The results folder itself is unusable (does not exist, is not a folder)."""


# Fields a search record must have for the report to place it on a plot; others are optional.
REQUIRED_RUN_FIELDS = ("dataset", "query_set", "method")
NUMERIC_RUN_FIELDS = (
    "k", "n_base", "n_query", "dim", "threads", "recall_at_1", "recall_at_k", "mean_dist_ratio",
    "max_dist_ratio", "latency_us_mean", "latency_us_p50", "latency_us_p99", "qps", "qps_all_threads",
    "build_s", "index_bytes", "dist_evals_mean", "exact_nn_rate",
    "load_s", "cached_build_s", "save_s", "index_file_bytes",
)


@dataclass
class Results:
    """Everything read from one results folder. Records are plain dicts (unknown fields kept, unused)."""

    root: str
    run_files: list[str] = field(default_factory=list)       # paths of search-run files read
    records: list[dict] = field(default_factory=list)        # every search record (ok and failed)
    streams: list[dict] = field(default_factory=list)        # stream records (kind "stream"), ok and failed
    environments: list[dict] = field(default_factory=list)   # one per run file, in file order
    datasets: dict[str, dict] = field(default_factory=dict)  # dataset name -> "dataset" block of a run file
    feature_kinds: dict[str, str] = field(default_factory=dict)  # dataset name -> "motion-matching" (pose: absent)
    transitions: dict | None = None                          # summary.json contents, or None
    transitions_file: str | None = None
    transitions_sweep: list[dict] = field(default_factory=list)  # every transitions summary read (keyframe-τ figure)
    traces: list[dict] = field(default_factory=list)         # trace dicts, each with "_file"
    pushes: dict | None = None                               # pushes.json (`posebench pushes`), or None
    pushes_file: str | None = None
    skipped: list[str] = field(default_factory=list)         # human-readable notes: file/record + reason
    missing: list[str] = field(default_factory=list)         # inputs that were not there at all

    def ok_records(self) -> list[dict]:
        return [r for r in self.records if r.get("status", "ok") == "ok"]

    def failed_records(self) -> list[dict]:
        return [r for r in self.records if r.get("status", "ok") != "ok"]


def _read_json(path: str) -> object:
    with open(path, "r", encoding="utf-8") as f:
        return json.load(f)


# The transitions summary has its own version: 2 = methods keyed by spec with kinds and deltas vs brute.
TRANSITIONS_SCHEMA_VERSION = 2


def check_schema(doc: object, path: str, kind: str | None = None, version: int = SCHEMA_VERSION) -> dict:
    """Returns ``doc`` if it is a dict with the given schema_version (and kind); raises SchemaError."""
    if not isinstance(doc, dict):
        raise SchemaError(f"{path}: expected a JSON object at top level, got {type(doc).__name__}")
    found = doc.get("schema_version")
    if found != version:
        raise SchemaError(
            f"{path}: unknown schema_version {found!r} (this report reads schema_version "
            f"{version}); rebuild the results with a matching posebench or update reports/")
    if kind is not None and doc.get("kind") not in (None, kind):
        raise SchemaError(f"{path}: kind is {doc.get('kind')!r}, expected {kind!r}")
    return doc


def _number(value: object) -> float:
    """JSON number (or numeric string, as ParamMap values may be) -> float; null/absent/bad -> NaN."""
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return math.nan
    return math.nan


def normalise_record(rec: dict) -> dict:
    """Copy of a search record with numeric fields as floats (NaN when absent) and params as dicts."""
    out = dict(rec)
    for name in NUMERIC_RUN_FIELDS:
        out[name] = _number(rec.get(name))
    for name in ("build_params", "query_params"):
        p = rec.get(name)
        out[name] = dict(p) if isinstance(p, dict) else {}
    out["status"] = rec.get("status") or "ok"
    out["library"] = rec.get("library") or "posebench"
    return out


MARKER = "posebench-results.json"   # RESULTS/posebench-results.json: {"schema_version": 1, "kind": "results-folder"}


def _run_file_paths(res: Results) -> list[str]:
    """RESULTS/runs/*.json, or RESULTS/*.json when there is no runs/ folder (as posebench gate reads)."""
    runs_dir = os.path.join(res.root, "runs")
    folder = runs_dir if os.path.isdir(runs_dir) else res.root
    names = sorted(n for n in os.listdir(folder) if n.endswith(".json") and n != MARKER)
    partial = sorted(n for n in os.listdir(folder) if n.endswith(".partial"))
    for n in partial:
        phase = ""
        try:
            phase = f" (last phase: {_read_json(os.path.join(folder, n)).get('phase')})"
        except (OSError, ValueError, AttributeError):
            pass
        res.skipped.append(f"{os.path.join(folder, n)}: a run that was still going or was killed{phase}; "
                           "not shown")
    if not names:
        res.missing.append(f"search runs (no folder {runs_dir})" if folder == res.root and not os.path.isdir(runs_dir)
                           else f"search runs (no *.json in {folder})")
    return [os.path.join(folder, n) for n in names]


def _feature_kind(doc: dict) -> str | None:
    """The run's feature kind: its dataset block's feature_kind, else what its signature's build options
    asked for (run files written before the field); None when neither says."""
    ds = doc.get("dataset")
    if isinstance(ds, dict) and isinstance(ds.get("feature_kind"), str):
        return ds["feature_kind"]
    try:
        build = json.loads(doc.get("signature") or "{}").get("build")
    except (TypeError, ValueError, AttributeError):
        return None
    return build.get("features") if isinstance(build, dict) and isinstance(build.get("features"), str) else None


def load_runs(res: Results) -> None:
    marker = os.path.join(res.root, MARKER)
    if os.path.isfile(marker):
        try:
            check_schema(_read_json(marker), marker)
        except ValueError as e:
            res.skipped.append(f"{marker}: not readable JSON ({e})")
    for path in _run_file_paths(res):
        try:
            doc = _read_json(path)
        except (OSError, ValueError) as e:
            res.skipped.append(f"{path}: not readable JSON ({e}); skipped")
            continue
        if isinstance(doc, dict) and "schema_version" not in doc and "records" not in doc and \
                not os.path.isdir(os.path.join(res.root, "runs")):
            continue    # some other JSON file at the top of a folder without runs/: not ours
        doc = check_schema(doc, path)
        if doc.get("kind") not in (None, "search-run"):
            res.skipped.append(f"{path}: kind {doc.get('kind')!r} is not a search-run; skipped")
            continue
        records = doc.get("records")
        if not isinstance(records, list):
            res.skipped.append(f"{path}: no 'records' list; skipped")
            continue
        if doc.get("complete") is False:
            res.skipped.append(f"{path}: marked incomplete; its ok records are shown")
        res.run_files.append(path)
        env = doc.get("environment") if isinstance(doc.get("environment"), dict) else {}
        res.environments.append({"_file": path, **env})
        ds = doc.get("dataset")
        if isinstance(ds, dict) and ds.get("name"):
            res.datasets.setdefault(str(ds["name"]), ds)
        kind = _feature_kind(doc)
        if kind and kind != "pose" and isinstance(doc.get("run"), dict) and doc["run"].get("dataset"):
            res.feature_kinds[str(doc["run"]["dataset"])] = kind
        for i, rec in enumerate(records):
            if not isinstance(rec, dict):
                res.skipped.append(f"{path}: record {i} is not an object; skipped")
                continue
            rec = normalise_record(rec)
            lacking = [f for f in REQUIRED_RUN_FIELDS if not rec.get(f)]
            if lacking:
                res.skipped.append(f"{path}: record {i} lacks {', '.join(lacking)}; skipped")
                continue
            rec["_file"] = path
            # Stream records (docs/streams.md) have their own section; they carry no recall.
            (res.streams if rec.get("kind") == "stream" else res.records).append(rec)


def load_transitions(res: Results) -> None:
    tdir = os.path.join(res.root, "transitions")
    path = os.path.join(tdir, "summary.json")
    if not os.path.isfile(path):
        res.missing.append(f"transitions (no {path})")
    else:
        try:
            doc = _read_json(path)
        except (OSError, ValueError) as e:
            res.skipped.append(f"{path}: not readable JSON ({e}); transitions not shown")
            doc = None
        if doc is not None:
            doc = check_schema(doc, path, kind="transitions", version=TRANSITIONS_SCHEMA_VERSION)
            ms = doc.get("methods")
            doc["methods"] = ({k: v for k, v in ms.items() if isinstance(v, dict)} if isinstance(ms, dict) else {})
            doc["scenarios"] = [s for s in doc.get("scenarios") or [] if isinstance(s, dict) and s.get("method")]
            res.transitions, res.transitions_file = doc, path
            res.transitions_sweep = [doc]
    traces_dir = os.path.join(tdir, "traces")
    names = sorted(n for n in os.listdir(traces_dir) if n.endswith(".json")) if os.path.isdir(traces_dir) else []
    if not names:
        res.missing.append(f"transition traces (no *.json in {traces_dir})")
    for name in names:
        tpath = os.path.join(traces_dir, name)
        try:
            doc = _read_json(tpath)
        except (OSError, ValueError) as e:
            res.skipped.append(f"{tpath}: not readable JSON ({e}); skipped")
            continue
        # Schema 2 adds the body and clip tracks (root velocity, height, lowest point); frames are as in 1.
        doc = check_schema(doc, tpath, kind="transition-trace", version=doc.get("schema_version")
                           if isinstance(doc, dict) and doc.get("schema_version") in (1, 2) else SCHEMA_VERSION)
        problem = _trace_problem(doc)
        if problem:
            res.skipped.append(f"{tpath}: {problem}; skipped")
            continue
        doc["_file"] = tpath
        res.traces.append(doc)


PUSHES_SCHEMA_VERSION = 1


def load_pushes(res: Results) -> None:
    """The push benchmark's document: ROOT/pushes.json, or ROOT/pushes/pushes.json (`make pushes`)."""
    paths = [os.path.join(res.root, "pushes.json"), os.path.join(res.root, "pushes", "pushes.json")]
    path = next((p for p in paths if os.path.isfile(p)), None)
    if path is None:
        res.missing.append(f"pushes (no {paths[1]})")
        return
    try:
        doc = _read_json(path)
    except (OSError, ValueError) as e:
        res.skipped.append(f"{path}: not readable JSON ({e}); pushes not shown")
        return
    doc = check_schema(doc, path, kind="pushes", version=PUSHES_SCHEMA_VERSION)
    for key in ("standing", "walking", "walking_baseline"):
        rows = doc.get(key)
        doc[key] = [r for r in rows if isinstance(r, dict)] if isinstance(rows, list) else []
    if not isinstance(doc.get("standing_limits"), dict):
        doc["standing_limits"] = {}
    res.pushes, res.pushes_file = doc, path


def _trace_problem(doc: dict) -> str | None:
    """Why a trace cannot be drawn, or None. Frames must be [[x,y,z] * len(joints)]."""
    joints, frames = doc.get("joints"), doc.get("frames")
    if not doc.get("method") or not doc.get("scenario_id"):
        return "lacks method or scenario_id"
    if not isinstance(joints, list) or not joints:
        return "no joints list"
    if not isinstance(frames, list) or not frames:
        return "no frames"
    for i, fr in enumerate(frames):
        if not isinstance(fr, list) or len(fr) != len(joints) or any(
                not isinstance(p, list) or len(p) != 3 for p in fr):
            return f"frame {i} is not {len(joints)} [x,y,z] positions"
    return None


def load_results(root: str) -> Results:
    """Reads a results folder. Raises ResultsError if it does not exist, SchemaError on a wrong version."""
    if not os.path.isdir(root):
        raise ResultsError(f"results folder {root!r} does not exist or is not a folder")
    res = Results(root=os.path.abspath(root))
    load_runs(res)
    load_transitions(res)
    load_pushes(res)
    return res


def load_many(roots) -> Results:
    """Reads several results folders as one (e.g. results/default and results/scaling): run records
    are concatenated; transitions come from the first folder that has them (others are named in
    `skipped`); a 'missing' note is kept only if no folder had that input."""
    parts = [load_results(r) for r in roots]
    if len(parts) == 1:
        return parts[0]
    out = Results(root=", ".join(p.root for p in parts))
    for p in parts:
        out.run_files += p.run_files
        out.records += p.records
        out.streams += p.streams
        out.environments += p.environments
        for name, ds in p.datasets.items():
            out.datasets.setdefault(name, ds)
        for name, kind_of in p.feature_kinds.items():
            out.feature_kinds.setdefault(name, kind_of)
        out.skipped += p.skipped
        if p.transitions is not None:
            out.transitions_sweep.append(p.transitions)
            if out.transitions is None:
                out.transitions, out.transitions_file, out.traces = p.transitions, p.transitions_file, p.traces
            else:
                out.skipped.append(f"{p.transitions_file}: transitions already read from "
                                   f"{out.transitions_file}; used only in the figures across runs (keyframe τ, budget, seeds, databases)")
        elif p.traces and not out.traces:
            out.traces = p.traces
        if p.pushes is not None:
            if out.pushes is None:
                out.pushes, out.pushes_file = p.pushes, p.pushes_file
            else:
                out.skipped.append(f"{p.pushes_file}: pushes already read from {out.pushes_file}; not shown")
    def kind(note):           # "transitions (no .../summary.json)" -> "transitions"
        return note.split(" (", 1)[0]
    for k in dict.fromkeys(kind(m) for p in parts for m in p.missing):
        notes = [[m for m in p.missing if kind(m) == k] for p in parts]
        if all(notes):        # missing everywhere: name it once (the first folder's note)
            out.missing.append(notes[0][0])
    return out


# ---------------------------------------------------------------- transition summaries

# The score table of summaries written before summary.json carried its own "scores" array (the
# pipeline's table, bench/pipeline/scores.h, as it was then).
BUILTIN_SCORES = tuple({"name": n, "unit": u, "label": lab, "better": "lower", "tie": t, "threshold": None}
                       for n, u, lab, t in (("settle_residual_cm", "cm", "settle residual", 0.1),
                                            ("blend_jump_cm", "cm", "jump into mocap", 0.1),
                                            ("foot_skate_cm", "cm", "foot skate", 0.1),
                                            ("jerk_ratio", "", "jerk ratio", 0.01),
                                            ("time_to_mocap_s", "s", "time to mocap", 0.01),
                                            ("settle_path_m", "m", "settle path", 0.001),
                                            ("penetration_cm", "cm", "penetration", 0.1),
                                            ("assist_work_j", "J", "assist work", 0.1)))


def transition_scores(summary) -> list[dict]:
    """The summary's score table: summary.json's "scores" array (name, unit, label, better, tie,
    threshold), or BUILTIN_SCORES for older summaries without one. Rows without a name are dropped."""
    rows = (summary or {}).get("scores") if isinstance(summary, dict) else None
    if not isinstance(rows, list) or not rows:
        return [dict(s) for s in BUILTIN_SCORES]
    out = []
    for r in rows:
        if isinstance(r, dict) and isinstance(r.get("name"), str):
            out.append({"name": r["name"], "unit": str(r.get("unit") or ""), "label": str(r.get("label") or r["name"]),
                        "better": "higher" if r.get("better") == "higher" else "lower",
                        "tie": _number(r.get("tie")), "threshold": r.get("threshold")})
    return out


def score_label(score: dict) -> str:
    """"settle residual (cm)"; a unitless score's label alone."""
    return f"{score['label']} ({score['unit']})" if score.get("unit") else score["label"]


def method_list(summary):
    """Per-method rows: schema 2's methods.<spec>.kinds.all plus method, latency_us_mean, by_kind, exact,
    build_s; a schema-1 list is returned as it is."""
    ms = (summary or {}).get("methods") or []
    if isinstance(ms, list):
        return ms
    out = []
    for spec, m in ms.items():
        kinds = dict((m or {}).get("kinds") or {})
        row = dict(kinds.get("all") or {})
        row.update({"method": spec, "latency_us_mean": row.get("search_latency_us_mean"), "exact": m.get("exact"),
                    "build_s": m.get("build_s"), "by_kind": {k: v for k, v in kinds.items() if k != "all"}})
        out.append(row)
    return out
