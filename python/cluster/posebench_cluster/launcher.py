"""Run one posebench job as N shards on a Dask cluster, retry what fails, merge at the end.

The plan (docs/cluster.md):
  1. transitions only, unless the user fixed the latencies: one task measures every method's search
     latency once (``posebench transitions ... --latency-only``), so all shards charge the same ones and
     their records agree (``results merge`` refuses shards with different latencies);
  2. one task per shard: ``posebench run|transitions ... --shard I/N --resume --out OUT/shards/shard-I``.
     ``--resume`` makes a retried or rescheduled shard go on from what its earlier attempt wrote (both
     commands write every finished unit durably), so a retry never redoes finished work;
  3. one task merges: ``posebench results merge OUT/shards/shard-* --out OUT/merged``.

Every task runs the posebench binary on a worker, so workers need the binary and the output folder at the
same paths (a shared filesystem); the launcher itself needs only Python and Dask.

Failures: a shard whose process exits non-zero raises in its task and Dask runs it again (``retries``); a
worker that dies mid-task (a lost node, a kill) has its task rescheduled by the scheduler on another worker
(up to ``distributed.scheduler.allowed-failures`` times). The posebench child gets SIGKILL when its worker
dies (PR_SET_PDEATHSIG, Linux), so a rescheduled shard never runs beside an orphan of its earlier attempt
writing the same folder.

Threads: ``launch`` blocks its caller until the merge finished or a shard failed for good.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import os
import shlex
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Callable, Sequence

COMMANDS = ("run", "transitions")


@dataclasses.dataclass
class Job:
    """One sharded job. ``extra`` are further options for every shard's command (after the config)."""

    command: str  # "run" or "transitions"
    config: str  # the command's --config
    out: Path  # OUT: shards under OUT/shards/, the merged folder OUT/merged
    shards: int
    binary: str = "posebench"
    data: str | None = None  # --data for every command (else the workers' POSEBENCH_DATA or default)
    extra: Sequence[str] = ()
    retries: int = 2

    def __post_init__(self) -> None:
        if self.command not in COMMANDS:
            raise ValueError(f"command must be one of {', '.join(COMMANDS)}, got {self.command!r}")
        if self.shards < 1:
            raise ValueError(f"shards must be >= 1, got {self.shards}")
        if self.retries < 0:
            raise ValueError(f"retries must be >= 0, got {self.retries}")
        # Absolute, so a worker started in another folder finds them (a shared filesystem, same paths).
        self.out = Path(self.out).absolute()
        self.config = str(Path(self.config).absolute())
        if "/" in self.binary:
            self.binary = str(Path(self.binary).absolute())
        if self.data:
            self.data = str(Path(self.data).absolute())

    def shard_dir(self, i: int) -> Path:
        return self.out / "shards" / f"shard-{i}"

    @property
    def merged(self) -> Path:
        return self.out / "merged"

    @property
    def latency_dir(self) -> Path:
        return self.out / "latency"

    def _global(self) -> list[str]:
        return [self.binary] + (["--data", self.data] if self.data else []) + ["-q"]

    def needs_latency_step(self) -> bool:
        """transitions in-loop, latencies not fixed by the user: measure once for every shard."""
        if self.command != "transitions":
            return False
        given = set(self.extra)
        if "--latency-file" in given or "--latency-us" in given or "--latency-only" in given:
            return False
        shared = any(a == "--handoff" and b == "shared" for a, b in zip(self.extra, list(self.extra)[1:]))
        return not shared and "--handoff=shared" not in given

    def latency_argv(self) -> list[str]:
        return self._global() + ["transitions", "--config", self.config, *self.extra, "--latency-only",
                                 "--out", str(self.latency_dir)]

    def shard_argv(self, i: int) -> list[str]:
        argv = self._global() + [self.command, "--config", self.config, *self.extra,
                                 "--shard", f"{i}/{self.shards}", "--resume", "--out", str(self.shard_dir(i))]
        if self.needs_latency_step():
            argv += ["--latency-file", str(self.latency_dir / "latency.json")]
        return argv

    def merge_argv(self) -> list[str]:
        return self._global() + ["results", "merge", *(str(self.shard_dir(i)) for i in range(self.shards)),
                                 "--out", str(self.merged)]


class ShardFailed(RuntimeError):
    """A task's posebench process exited non-zero; the message holds its command and the log's tail."""


def _die_with(parent: int) -> Callable[[], None]:
    """For the child between fork and exec: SIGKILL when the worker dies (checked once more after the
    prctl, in case the worker died before it took effect)."""
    def set_death_signal() -> None:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:
            os._exit(1)
    return set_death_signal


def run_logged(argv: Sequence[str], log: str) -> int:
    """Runs ``argv`` with stdout and stderr appended to ``log``; raises ShardFailed on a non-zero exit.
    This is the function every task runs on a worker (pure: its inputs name everything)."""
    Path(log).parent.mkdir(parents=True, exist_ok=True)
    with open(log, "ab") as f:
        f.write(f"$ {shlex.join(argv)}\n".encode())
        f.flush()
        rc = subprocess.run(list(argv), stdout=f, stderr=subprocess.STDOUT,
                            preexec_fn=_die_with(os.getpid()) if sys.platform.startswith("linux") else None).returncode
    if rc != 0:
        tail = Path(log).read_text(errors="replace").splitlines()[-15:]
        raise ShardFailed(f"exit {rc}: {shlex.join(argv)}\n  " + "\n  ".join(tail))
    return rc


def launch(job: Job, client, progress: Callable[[str], None] | None = None) -> Path:
    """Runs ``job`` on the Dask ``client``'s cluster and returns the merged folder. Raises ShardFailed
    (or the task's error) when a shard still fails after its retries, naming the shard and its log."""
    say = progress or (lambda line: None)
    if job.merged.exists():
        raise FileExistsError(f"{job.merged} exists: the job was merged already; give another --out or remove it")
    logs = job.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    (job.out / "job.json").write_text(json.dumps({
        "command": job.command, "config": job.config, "shards": job.shards, "extra": list(job.extra),
        "binary": job.binary, "data": job.data}, indent=1) + "\n")
    token = uuid.uuid4().hex[:8]  # task keys unique to this launch (a client may launch a job twice)
    if job.needs_latency_step():
        if (job.latency_dir / "latency.json").exists():  # a relaunch charges what the first launch measured
            say(f"latency: reusing {job.latency_dir / 'latency.json'}")
        else:
            say("latency: measuring every method's search latency once for all shards")
            client.submit(run_logged, job.latency_argv(), str(logs / "latency.log"), key=f"posebench-latency-{token}",
                          retries=job.retries, pure=False).result()
    t0 = time.monotonic()
    futures = {client.submit(run_logged, job.shard_argv(i), str(logs / f"shard-{i}.log"),
                             key=f"posebench-shard-{i}-of-{job.shards}-{token}", retries=job.retries, pure=False): i
               for i in range(job.shards)}
    say(f"submitted {job.shards} shard(s) of `posebench {job.command}` (retries {job.retries}), logs in {logs}")
    from distributed import as_completed  # the launcher's one dependency, imported where it is used

    done = 0
    for future in as_completed(futures):
        i = futures[future]
        try:
            future.result()
        except Exception as e:
            for f in futures:
                f.cancel()
            raise ShardFailed(f"shard {i}/{job.shards} failed after {job.retries} retries "
                              f"(log {logs / f'shard-{i}.log'}): {e}") from e
        done += 1
        say(f"shard {i}/{job.shards} done ({done}/{job.shards}, {time.monotonic() - t0:.0f} s)")
    client.submit(run_logged, job.merge_argv(), str(logs / "merge.log"), key=f"posebench-merge-{token}",
                  pure=False).result()
    say(f"merged into {job.merged}")
    return job.merged
