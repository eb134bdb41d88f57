"""Shards that merge exactly (docs/cluster.md): `posebench run --shard auto` under a Slurm array's
variables and `posebench transitions --shard I/N`, merged by `posebench results merge`, equal one unsharded
run in every field but timings and hosts. Each test runs the real binary on the tiny data."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import assert_same_runs, posebench, without_timing


@pytest.fixture(scope="module")
def run_config(env, tmp_path_factory):
    """A small sweep on the tiny database: exact and approximate methods, two query sets."""
    root = tmp_path_factory.mktemp("runs")
    db = root / "tiny"
    posebench(env, "data", "build", "tiny", "--out", db, "-q")
    config = {"name": "shards", "k": 10, "threads": [1], "query_sets": ["heldout", "perturbed"], "max_queries": 100,
              "datasets": [{"name": "tiny", "path": str(db)}],
              "methods": ["brute", "kdtree", "lsh", {"spec": "bbd", "query": [{"eps": 0}, {"eps": 0.2}]}, "hnswlib",
                          "decoupled"]}
    (root / "c.json").write_text(json.dumps(config))
    single = root / "single"
    posebench(env, "run", "--config", root / "c.json", "--out", single, "-q")
    return root, single


def test_four_slurm_array_tasks_merge_into_the_unsharded_run(env, run_config):
    root, single = run_config
    shards = []
    for task in range(10, 14):  # sbatch --array=10-13
        out = root / f"slurm-{task}"
        slurm = {"SLURM_ARRAY_TASK_ID": str(task), "SLURM_ARRAY_TASK_COUNT": "4", "SLURM_ARRAY_TASK_MIN": "10",
                 "SLURM_ARRAY_TASK_MAX": "13", "SLURM_ARRAY_TASK_STEP": "1"}
        listed = posebench(env, "run", "--config", root / "c.json", "--out", out, "--shard", "auto", "--list",
                           extra_env=slurm)
        indexes = [int(line.split()[0]) for line in listed.stdout.splitlines() if line.strip()[:1].isdigit()]
        assert indexes and all(i % 4 == task - 10 for i in indexes), listed.stdout
        posebench(env, "run", "--config", root / "c.json", "--out", out, "--shard", "auto", "-q", extra_env=slurm)
        shards.append(out)
    r = posebench(env, "results", "merge", *shards[:3], "--out", root / "merged-3", check=False)
    assert r.returncode == 1 and "shard(s) 3 of 4 of config 'shards' are missing" in r.stderr, r.stderr
    posebench(env, "results", "merge", *shards, "--out", root / "merged-slurm", "-q")
    assert not (root / "merged-slurm" / "shards").exists()  # the merged folder is one sweep
    assert_same_runs(root / "merged-slurm", single)


def test_kubernetes_index_needs_a_count_and_a_stepped_slurm_array_is_refused(env, run_config):
    root, _ = run_config
    r = posebench(env, "run", "--config", root / "c.json", "--out", root / "k", "--shard", "auto",
                  extra_env={"JOB_COMPLETION_INDEX": "1"}, check=False)
    assert r.returncode == 2 and "POSEBENCH_SHARD_COUNT" in r.stderr, r.stderr
    r = posebench(env, "run", "--config", root / "c.json", "--out", root / "k", "--shard", "auto", "--list",
                  extra_env={"JOB_COMPLETION_INDEX": "1", "POSEBENCH_SHARD_COUNT": "3"})
    assert r.returncode == 0
    r = posebench(env, "run", "--config", root / "c.json", "--out", root / "k", "--shard", "auto",
                  extra_env={"SLURM_ARRAY_TASK_ID": "2", "SLURM_ARRAY_TASK_COUNT": "2", "SLURM_ARRAY_TASK_MIN": "0",
                             "SLURM_ARRAY_TASK_STEP": "2"}, check=False)
    assert r.returncode == 2 and "SLURM_ARRAY_TASK_STEP=2" in r.stderr, r.stderr
    r = posebench(env, "run", "--config", root / "c.json", "--out", root / "k", "--shard", "auto", check=False)
    assert r.returncode == 2 and "JOB_COMPLETION_INDEX" in r.stderr and "SLURM_ARRAY_TASK_ID" in r.stderr, r.stderr


# ---- transitions ----

SCENARIOS = 200


def transitions(env, out, *extra):
    # The tiny DeepMimic clips (a walk and a getup): walk hits; brute and kdtree deciding their own
    # hand-offs in the loop, their latencies fixed so that every shard charges the same delays.
    return posebench(env, "transitions", "--dataset", "tiny", "--kinds", "walk-hit", "--methods", "brute,kdtree",
                     "--scenarios", SCENARIOS, "--seed", 7, "--traces", 2, "--latency-us", "brute=2500",
                     "--latency-us", "kdtree=30", "--out", out, "-q", *extra)


@pytest.fixture(scope="module")
def transition_shards(env, tmp_path_factory):
    root = tmp_path_factory.mktemp("transitions")
    transitions(env, root / "single")
    shards = [root / f"t{i}" for i in range(4)]
    for i, out in enumerate(shards):
        transitions(env, out, "--shard", f"{i}/4")
    return root, shards


def comparable_summary(doc: dict) -> dict:
    doc = without_timing(doc)
    for k in ("environment", "timing", "shard"):
        doc.pop(k, None)
    return doc


def test_transition_shards_merge_into_the_unsharded_run(env, transition_shards):
    root, shards = transition_shards
    merged = root / "merged"
    posebench(env, "results", "merge", *reversed(shards), "--out", merged, "-q")  # order given does not matter
    single = root / "single"
    a, b = json.loads((merged / "summary.json").read_text()), json.loads((single / "summary.json").read_text())
    assert len(a["scenarios"]) == SCENARIOS * 2
    assert a["shard"]["merged_from"] == 4
    # Records, per-method summaries with their bootstrap intervals, config, streams: all the same.
    assert comparable_summary(a) == comparable_summary(b)
    assert a["methods"]["kdtree"]["kinds"]["all"]["delta_vs_brute"]["failed"]["ci95_hi"] is not None
    # Files: the same records (their measured search latencies aside), and the same trajectories, traces,
    # streams and hand-off queries byte for byte.
    def files(folder: Path) -> set[str]:
        return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and p.name != "summary.json"}
    assert files(merged) == files(single)
    for rel in files(single):
        if rel.startswith("records/") and rel.endswith(".json"):
            assert without_timing(json.loads((merged / rel).read_text())) == \
                without_timing(json.loads((single / rel).read_text())), rel
        else:
            assert (merged / rel).read_bytes() == (single / rel).read_bytes(), rel
    assert len(list((single / "traces").glob("*.json"))) >= 4  # 2 chosen + failure kinds, x 2 methods


def test_transition_merge_refuses_a_missing_an_unfinished_or_a_foreign_shard(env, transition_shards, tmp_path):
    root, shards = transition_shards
    r = posebench(env, "results", "merge", *shards[:3], "--out", tmp_path / "m1", check=False)
    assert r.returncode != 0 and "shard(s) 3 of 4 are missing" in r.stderr, r.stderr
    r = posebench(env, "results", "merge", shards[0], shards[0], "--out", tmp_path / "m2", check=False)
    assert r.returncode != 0 and "same folder" in r.stderr, r.stderr
    # A shard killed before its summary: only records/ and latency.json.
    killed = tmp_path / "killed"
    (killed / "records").mkdir(parents=True)
    (killed / "latency.json").write_text("{}")
    r = posebench(env, "results", "merge", *shards[:3], killed, "--out", tmp_path / "m3", check=False)
    assert r.returncode != 0 and "did not finish" in r.stderr and str(killed) in r.stderr, r.stderr
    # Another seed's shard 3: its config differs.
    other = tmp_path / "other"
    posebench(env, "transitions", "--dataset", "tiny", "--kinds", "walk-hit", "--methods", "brute,kdtree",
              "--scenarios", 8, "--seed", 8, "--traces", 2, "--latency-us", "brute=2500", "--latency-us", "kdtree=30",
              "--out", other, "-q", "--shard", "3/4")
    r = posebench(env, "results", "merge", *shards[:3], other, "--out", tmp_path / "m4", check=False)
    assert r.returncode != 0 and "config." in r.stderr and "do not belong to one run" in r.stderr, r.stderr
    assert not (tmp_path / "m1").exists() and not (tmp_path / "m4").exists()


def test_latency_only_measures_once_for_the_shards_and_bad_shards_are_usage_errors(env, tmp_path):
    out = tmp_path / "latency"
    r = posebench(env, "transitions", "--dataset", "tiny", "--kinds", "walk-hit", "--methods", "brute,kdtree",
                  "--latency-only", "--out", out, "-q")
    latency = json.loads((out / "latency.json").read_text())
    assert sorted(latency) == ["brute", "kdtree"] and all(v > 0 for v in latency.values()), latency
    assert not (out / "summary.json").exists() and not list((out / "records").glob("*.json"))
    for bad in ("4/4", "-1/4", "1-4"):
        r = posebench(env, "transitions", "--dataset", "tiny", "--shard", bad, "--out", tmp_path / "x", check=False)
        assert r.returncode == 2 and "--shard" in r.stderr, (bad, r.stderr)
    r = posebench(env, "transitions", "--dataset", "tiny", "--shard", "auto", "--out", tmp_path / "x", check=False,
                  extra_env={"JOB_COMPLETION_INDEX": "0"})
    assert r.returncode == 2 and "POSEBENCH_SHARD_COUNT" in r.stderr, r.stderr
