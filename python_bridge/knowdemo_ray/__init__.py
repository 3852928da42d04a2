"""knowdemo_ray: runs `knowdemo generate --attempts START..END` shards as Ray tasks and merges them.

A generation run is a deterministic function of (task, settings, seed, attempt range), so a budget split into
shards of `--shard-size` attempts, each run by the `knowdemo` binary on some node of a Ray cluster, merges
(`knowdemo dataset merge`) into the same bytes as one process running every attempt. See `docs/cluster.md`.
"""

from .driver import Shard, plan_shards, run

__all__ = ["Shard", "plan_shards", "run"]
