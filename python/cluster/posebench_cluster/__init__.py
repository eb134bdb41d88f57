"""posebench_cluster: run a posebench benchmark or transitions job as shards on a Dask cluster, with
retries, resume and the merge at the end (docs/cluster.md). Not part of the ``posebench`` wheel, which
holds no binary: this module drives the ``posebench`` executable on the cluster's workers."""

from .launcher import COMMANDS, Job, ShardFailed, launch, run_logged

__all__ = ["COMMANDS", "Job", "ShardFailed", "launch", "run_logged"]
