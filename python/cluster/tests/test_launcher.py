"""python -m posebench_cluster on a local Dask cluster of 2 worker processes: the gate config as 4 shards,
one worker killed while it runs a shard, and the merged folder still equal to one unsharded gate run
(every field but timings and hosts). Also: a shard that keeps failing fails the launch, naming its log."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest

from conftest import BINARY, REPO, assert_same_runs, posebench

distributed = pytest.importorskip("distributed")

from posebench_cluster import Job, ShardFailed, launch  # noqa: E402
from posebench_cluster.__main__ import detect_command, main  # noqa: E402

GATE = REPO / "bench" / "configs" / "gate.json"


@pytest.fixture(scope="module")
def cluster():
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = distributed.Client(c)
    yield client
    client.close()
    c.close()


@pytest.fixture(scope="module")
def gate_env():
    # The gate's databases come from the real data; the shared cache saves building them twice (the
    # cache's own lock keeps concurrent builders apart).
    e = dict(os.environ)
    for k in [k for k in e if k.startswith("SLURM_") or k in ("JOB_COMPLETION_INDEX", "POSEBENCH_SHARD_COUNT")]:
        del e[k]
    return e


def kill_a_busy_worker(client, job: Job, stop: threading.Event) -> list[str]:
    """Waits until a worker runs a shard that has started writing, then SIGKILLs that worker's process
    (its posebench child dies with it). Returns the shard keys it was processing."""
    while not stop.is_set():
        processing = client.processing()
        busy = {w: keys for w, keys in processing.items() if any("posebench-shard" in str(k) for k in keys)}
        started = any((job.shard_dir(i) / "runs").is_dir() and any((job.shard_dir(i) / "runs").iterdir())
                      for i in range(job.shards))
        if busy and started:
            worker, keys = next(iter(busy.items()))
            pid = client.run(os.getpid, workers=[worker])[worker]
            os.kill(pid, signal.SIGKILL)
            return [str(k) for k in keys]
        time.sleep(0.2)
    return []


def test_gate_on_two_workers_survives_a_killed_worker_and_merges_like_one_run(cluster, gate_env, tmp_path):
    single = tmp_path / "single"
    posebench(gate_env, "run", "--config", GATE, "--out", single, "-q")
    job = Job(command=detect_command(GATE), config=str(GATE), out=tmp_path / "job", shards=4, binary=str(BINARY),
              retries=2)
    assert job.command == "run"
    stop = threading.Event()
    killed: list[str] = []
    killer = threading.Thread(target=lambda: killed.extend(kill_a_busy_worker(cluster, job, stop)))
    killer.start()
    try:
        merged = launch(job, cluster)
    finally:
        stop.set()
        killer.join()
    assert killed, "no worker was killed mid-shard: the test did not test recovery"
    # The killed shard ran again on a worker (its log shows a second attempt) and resumed.
    attempts = {i: (job.out / "logs" / f"shard-{i}.log").read_text().count("$ ") for i in range(job.shards)}
    assert max(attempts.values()) >= 2, attempts
    assert_same_runs(merged, single)


def test_a_shard_that_keeps_failing_fails_the_launch_naming_its_log(cluster, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"datasets": [{"name": "no-such-dataset"}], "methods": ["brute"]}')
    job = Job(command="run", config=str(bad), out=tmp_path / "job", shards=2, binary=str(BINARY), retries=1)
    with pytest.raises(ShardFailed, match=r"shard \d/2 failed after 1 retries \(log .*shard-\d\.log\)"):
        launch(job, cluster)
    assert not job.merged.exists()


def test_command_line_checks_its_inputs(tmp_path, capsys):
    assert main(["--local-workers", "1", str(tmp_path / "missing.json"), "--out", str(tmp_path / "o")]) == 2
    assert "no config" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(GATE), "--out", str(tmp_path / "o")])  # neither --scheduler nor --local-workers
    transitions = REPO / "bench" / "configs" / "transitions.json"
    assert detect_command(transitions) == "transitions"
    job = Job(command="transitions", config=str(transitions), out=tmp_path / "t", shards=3, binary="posebench")
    assert job.needs_latency_step()
    argv = job.shard_argv(2)
    assert argv[argv.index("--shard") + 1] == "2/3" and "--resume" in argv and "--latency-file" in argv
    shared = Job(command="transitions", config=str(transitions), out=tmp_path / "t", shards=3, extra=["--handoff", "shared"])
    assert not shared.needs_latency_step() and "--latency-file" not in shared.shard_argv(0)
    with pytest.raises(ValueError, match="shards must be >= 1"):
        Job(command="run", config=str(GATE), out=tmp_path, shards=0)
