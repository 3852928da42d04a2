"""`knowdemo-ray generate TASK_DIR --budget N --shard-size K --out DIR [...] [-- GENERATE_ARGS...]`.

Exit codes: 0 merged; 2 bad input (a missing task folder or binary, a non-empty --out, a shard that exits
with an error, a failed merge); 1 anything else (a Ray error after its retries).
"""

from __future__ import annotations

import argparse
import json
import sys

from .driver import ShardFailed, run


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="knowdemo-ray", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser(
        "generate",
        help="run `knowdemo generate` shards on a Ray cluster and merge them",
        description="Runs the attempts of one generation run as shards of `knowdemo generate --attempts` on Ray "
        "and merges them; arguments after `--` go to every `knowdemo generate` (settings such as "
        "--no-images, --image-size, --no-guidance must be the same for every shard, and are).",
    )
    g.add_argument("task", help="the task folder (knowledge.json, scene.json), reachable by every worker")
    g.add_argument("--budget", type=int, required=True, help="attempts in all")
    g.add_argument("--shard-size", type=int, required=True, help="attempts per shard (one Ray task each)")
    g.add_argument("--out", required=True, help="the merged dataset's folder (must be absent or empty)")
    g.add_argument("--seed", type=int, default=0, help="the run seed (default 0)")
    g.add_argument("--first", type=int, default=0, help="the first attempt number (default 0)")
    g.add_argument(
        "--address",
        default=None,
        help="a running cluster: `auto` or HOST:PORT (ray://HOST:PORT for Ray Client); default: start a local "
        "Ray instance on this machine",
    )
    g.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    g.add_argument("--jobs-per-shard", type=int, default=1, help="`knowdemo generate --jobs` of each shard, and the CPUs it reserves")
    g.add_argument("--binary", default=None, help="the knowdemo binary as the workers see it (default: on PATH, else the project's release build)")
    g.add_argument("--shards-dir", default=None, help="where shard folders go (default: OUT.shards beside OUT)")
    g.add_argument("--max-retries", type=int, default=3, help="retries of a shard whose worker or node died (default 3)")
    g.add_argument("--runtime-env", default=None, help="a Ray runtime environment as JSON (e.g. {\"working_dir\": \".\"})")
    return p


def parse(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """The driver's options and the arguments for `knowdemo generate`: everything after the first `--`,
    unchanged. The driver's own options may come before or after the task folder."""
    cut = argv.index("--") if "--" in argv else len(argv)
    return parser().parse_args(argv[:cut]), argv[cut + 1 :]


def main(argv: list[str] | None = None) -> int:
    args, extra = parse(list(sys.argv[1:] if argv is None else argv))
    for forbidden in ("--attempts", "--budget", "--seed", "--out", "--jobs", "--resume", "--append"):
        if forbidden in extra:
            print(f"knowdemo-ray: error: {forbidden} is set by the driver; pass it as a knowdemo-ray option", file=sys.stderr)
            return 2
    try:
        runtime_env = json.loads(args.runtime_env) if args.runtime_env else None
    except json.JSONDecodeError as e:
        print(f"knowdemo-ray: error: --runtime-env is not JSON: {e}", file=sys.stderr)
        return 2
    try:
        run(
            args.task,
            args.budget,
            args.shard_size,
            args.out,
            seed=args.seed,
            first=args.first,
            address=args.address,
            num_cpus=args.num_cpus,
            jobs_per_shard=args.jobs_per_shard,
            binary=args.binary,
            extra_args=extra,
            shards_dir=args.shards_dir,
            max_retries=args.max_retries,
            runtime_env=runtime_env,
        )
    except (ValueError, FileNotFoundError, FileExistsError, ShardFailed) as e:
        print(f"knowdemo-ray: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # a Ray task error wraps the shard's exception
        cause = getattr(e, "cause", None)
        if isinstance(cause, ShardFailed):
            print(f"knowdemo-ray: error: {cause}", file=sys.stderr)
            return 2
        print(f"knowdemo-ray: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0
