"""python -m posebench_cluster: see --help and docs/cluster.md."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .launcher import COMMANDS, Job, ShardFailed, launch

EPILOG = """\
examples:
  python -m posebench_cluster --scheduler tcp://head:8786 bench/configs/gate.json --out /shared/gate
  python -m posebench_cluster --local-workers 2 --shards 4 bench/configs/transitions.json --out R \\
      -- --scenarios 1000 --seed 1010
Options after `--` go to every shard's `posebench run|transitions` command. The merged folder is
OUT/merged; shards are in OUT/shards/, their logs in OUT/logs/. Running the same command again resumes:
finished shards are kept (--resume), only the rest run."""


def detect_command(config: Path) -> str:
    """`run` for a benchmark config (it lists "datasets"), `transitions` for a transitions config."""
    try:
        doc = json.loads(config.read_text())
    except (OSError, ValueError) as e:
        raise SystemExit(f"posebench_cluster: cannot read the config {config}: {e}")
    if not isinstance(doc, dict):
        raise SystemExit(f"posebench_cluster: {config} is not a JSON object")
    return "run" if "datasets" in doc else "transitions"


def parse(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    extra: list[str] = []
    if "--" in argv:
        at = argv.index("--")
        argv, extra = argv[:at], argv[at + 1:]
    p = argparse.ArgumentParser(prog="python -m posebench_cluster", description=__doc__.split(":")[0] +
                                ": run a posebench job as shards on a Dask cluster, retry, merge.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--scheduler", metavar="ADDR", help="a running Dask scheduler (tcp://host:8786)")
    where.add_argument("--local-workers", type=int, metavar="N",
                       help="start a local cluster of N worker processes (one thread each) for this job")
    p.add_argument("config", type=Path, help="a posebench run config or transitions config (JSON)")
    p.add_argument("--out", type=Path, required=True, help="job folder (shards, logs, merged)")
    p.add_argument("--command", choices=COMMANDS, help="default: from the config (\"datasets\" -> run)")
    p.add_argument("--shards", type=int, help="number of shards (default: the cluster's worker count)")
    p.add_argument("--binary", default="posebench", help="the posebench executable on the workers")
    p.add_argument("--data", help="mocap data directory on the workers (posebench --data)")
    p.add_argument("--retries", type=int, default=2, help="times a failed shard is run again (default 2)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    return p.parse_args(argv), extra


def main(argv: list[str] | None = None) -> int:
    args, extra = parse(sys.argv[1:] if argv is None else argv)
    if not args.config.is_file():
        print(f"posebench_cluster: no config at {args.config}", file=sys.stderr)
        return 2
    from distributed import Client, LocalCluster

    say = (lambda line: None) if args.quiet else (lambda line: print(f"[posebench_cluster] {line}", file=sys.stderr))
    cluster = None
    try:
        if args.local_workers is not None:
            if args.local_workers < 1:
                print("posebench_cluster: --local-workers must be >= 1", file=sys.stderr)
                return 2
            cluster = LocalCluster(n_workers=args.local_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(args.scheduler)
        with client:
            shards = args.shards or max(1, len(client.scheduler_info().get("workers", {})))
            job = Job(command=args.command or detect_command(args.config), config=str(args.config), out=args.out,
                      shards=shards, binary=args.binary, data=args.data, extra=extra, retries=args.retries)
            merged = launch(job, client, say)
        print(merged)
        return 0
    except (ShardFailed, FileExistsError, ValueError) as e:
        print(f"posebench_cluster: {e}", file=sys.stderr)
        return 1
    finally:
        if cluster is not None:
            cluster.close()


if __name__ == "__main__":
    sys.exit(main())
