"""load.py: schema checks, unknown fields ignored, bad files skipped and named."""

import json
import os
import subprocess
import sys

import pytest

from reports.load import ResultsError, SchemaError, load_results

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_fixture_loads_everything(fixture_dir):
    res = load_results(fixture_dir)
    assert len(res.run_files) == 22   # 12 cmu + failed + scaling + 7 bandai + streams
    assert len(res.failed_records()) == 1 and res.failed_records()[0]["method"] == "flann-auto"
    assert res.transitions is not None and len(res.transitions["scenarios"]) == 40
    assert sorted(t["method"] for t in res.traces) == ["brute", "lsh(tables=16,bits=12,probes=4)"]
    assert res.skipped == [] and res.missing == []
    # ParamMap values arrive as strings; numeric fields become floats; unknown fields are kept, unused.
    r = next(r for r in res.records if r["method"] == "kdtree" and r["dataset"] == "cmu")
    assert r["build_params"] == {"leaf": "8"} and isinstance(r["latency_us_mean"], float)


def test_unknown_schema_version_names_the_file(fixture_copy):
    path = fixture_copy / "runs" / "cmu__kdtree_leaf-8.json"
    doc = json.loads(path.read_text())
    doc["schema_version"] = 2
    path.write_text(json.dumps(doc))
    with pytest.raises(SchemaError, match=r"cmu__kdtree_leaf-8\.json: unknown schema_version 2"):
        load_results(str(fixture_copy))
    # The command line turns it into a one-line error and exit status 2, not a traceback.
    p = subprocess.run([sys.executable, "-m", "reports", str(fixture_copy), "--out", str(fixture_copy / "o")],
                       cwd=REPO, capture_output=True, text=True)
    assert p.returncode == 2
    assert "cmu__kdtree_leaf-8.json: unknown schema_version 2" in p.stderr and "Traceback" not in p.stderr


def test_unknown_schema_in_transitions_and_traces(fixture_copy):
    path = fixture_copy / "transitions" / "traces" / "brute__s003.json"
    doc = json.loads(path.read_text())
    del doc["schema_version"]
    path.write_text(json.dumps(doc))
    with pytest.raises(SchemaError, match=r"brute__s003\.json: unknown schema_version None"):
        load_results(str(fixture_copy))


def test_truncated_file_is_skipped_and_named(fixture_copy):
    path = fixture_copy / "runs" / "cmu__lsh_tables-16_bits-12.json"
    path.write_text(path.read_text()[:200])
    res = load_results(str(fixture_copy))
    assert len(res.run_files) == 21
    assert any("cmu__lsh_tables-16_bits-12.json: not readable JSON" in s for s in res.skipped)


def test_bad_trace_frame_is_skipped(fixture_copy):
    path = fixture_copy / "transitions" / "traces" / "lsh__s003.json"
    doc = json.loads(path.read_text())
    doc["frames"][5] = doc["frames"][5][:15]
    path.write_text(json.dumps(doc))
    res = load_results(str(fixture_copy))
    assert [t["method"] for t in res.traces] == ["brute"]
    assert any("lsh__s003.json: frame 5 is not 16 [x,y,z] positions" in s for s in res.skipped)


def test_missing_results_folder(tmp_path):
    with pytest.raises(ResultsError, match="does not exist"):
        load_results(str(tmp_path / "nope"))


def test_results_marker_with_other_schema_is_an_error(fixture_copy):
    (fixture_copy / "posebench-results.json").write_text('{"schema_version": 3, "kind": "results-folder"}')
    with pytest.raises(SchemaError, match=r"posebench-results\.json: unknown schema_version 3"):
        load_results(str(fixture_copy))


def test_partial_run_is_named_and_flat_folder_is_read(fixture_copy, tmp_path):
    runs = fixture_copy / "runs"
    (runs / "cmu__x.json.partial").write_text('{"phase": "building", "records": []}')
    res = load_results(str(fixture_copy))
    assert any("cmu__x.json.partial: a run that was still going or was killed (last phase: building)" in s
               for s in res.skipped)
    # a folder holding run files directly (no runs/), as `posebench gate --results DIR` also accepts
    flat = tmp_path / "flat"
    flat.mkdir()
    for name in ("cmu__brute.json", "cmu__kdtree_leaf-8.json"):
        (flat / name).write_text((runs / name).read_text())
    (flat / "posebench-results.json").write_text('{"schema_version": 1, "kind": "results-folder"}')
    res = load_results(str(flat))
    assert len(res.run_files) == 2 and len(res.ok_records()) == 8


def test_several_folders_read_as_one(fixture_copy, tmp_path):
    from reports.load import load_many
    scaling = tmp_path / "scaling" / "runs"
    scaling.mkdir(parents=True)
    (fixture_copy / "runs" / "scaling__cmu.json").rename(scaling / "scaling__cmu.json")
    res = load_many([str(fixture_copy), str(tmp_path / "scaling")])
    assert len(res.run_files) == 22 and sum(1 for r in res.records if r.get("scale_of")) == 9
    assert res.transitions is not None and len(res.traces) == 2
    assert res.missing == []          # the second folder lacks transitions, the first has them
    res = load_many([str(tmp_path / "scaling"), str(tmp_path / "scaling")])
    assert [m.split(" (")[0] for m in res.missing] == ["transitions", "transition traces", "pushes"]
