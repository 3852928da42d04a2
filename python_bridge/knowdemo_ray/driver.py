"""The Ray driver: shards of a generation run as Ray tasks, each running the `knowdemo` binary.

A shard is the attempt range `START..END` (END exclusive) of one run (task, settings, seed). Each shard runs
`knowdemo generate TASK --attempts START..END --seed S --out TMP ...` on a worker into a temporary folder
beside its final place and is renamed to `SHARDS_DIR/shard_START_END` when the binary exits 0, so a shard
folder is either complete or absent. A shard whose worker process or node dies is retried by Ray
(`max_retries`); a shard that exits with an error (bad input: exit 2) is not. Shards already complete in
`SHARDS_DIR` are not run again, so a driver run that was itself killed continues where it stopped. At the
end `knowdemo dataset merge` writes the merged dataset, byte for byte what one process running every
attempt writes.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

# The project's release binary, used when no --binary is given and `knowdemo` is not on PATH.
_PROJECT_BINARY = Path(__file__).resolve().parents[2] / "target" / "release" / "knowdemo"

_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class Shard:
    """Attempts `start..end` (end exclusive) of a run."""

    start: int
    end: int

    @property
    def name(self) -> str:
        return f"shard_{self.start:06d}_{self.end:06d}"

    @property
    def attempts(self) -> str:
        return f"{self.start}..{self.end}"


class ShardKilled(RuntimeError):
    """The shard's `knowdemo` process was killed by a signal (retried like a dead worker)."""


class ShardFailed(RuntimeError):
    """The shard's `knowdemo` process exited with an error (not retried: the same input fails again)."""


def plan_shards(budget: int, shard_size: int, first: int = 0) -> list[Shard]:
    """The shards of attempts `first..first+budget` in ranges of at most `shard_size` attempts."""
    if budget < 1:
        raise ValueError(f"--budget must be at least 1 (got {budget})")
    if shard_size < 1:
        raise ValueError(f"--shard-size must be at least 1 (got {shard_size})")
    if first < 0:
        raise ValueError(f"--first must not be negative (got {first})")
    return [
        Shard(start, min(start + shard_size, first + budget))
        for start in range(first, first + budget, shard_size)
    ]


def find_binary(binary: str | os.PathLike | None) -> Path:
    """The `knowdemo` binary: the one given, else `knowdemo` on PATH, else the project's release build."""
    if binary is not None:
        path = Path(binary)
    elif shutil.which("knowdemo"):
        path = Path(shutil.which("knowdemo"))
    else:
        path = _PROJECT_BINARY
    if not path.is_file() or not os.access(path, os.X_OK):
        raise FileNotFoundError(
            f"knowdemo binary not found at {path}: build it (scripts/setup) or pass --binary PATH"
        )
    return path.resolve()


def _die_with_parent() -> None:
    """In the child: be killed when the worker process that started it dies (no orphaned shard runs)."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def read_summary(shard_dir: Path) -> dict:
    with open(shard_dir / "summary.json", encoding="utf-8") as f:
        return json.load(f)


def run_shard(
    binary: str,
    task_dir: str,
    shard: Shard,
    seed: int,
    shards_dir: str,
    jobs: int,
    extra_args: Sequence[str],
) -> dict:
    """Runs one shard to its final folder (or finds it there) and returns its summary's counts."""
    final = Path(shards_dir) / shard.name
    if (final / "summary.json").is_file():
        summary = read_summary(final)
        return {"shard": shard.name, "verified": summary.get("verified", 0), "attempts": summary.get("attempts", 0), "reused": True}
    tmp = Path(shards_dir) / f".{shard.name}.{uuid.uuid4().hex}"
    cmd = [
        binary, "generate", task_dir,
        "--attempts", shard.attempts,
        "--seed", str(seed),
        "--out", str(tmp),
        "--jobs", str(jobs),
        *extra_args,
    ]
    log = Path(shards_dir) / f".{shard.name}.log"
    with open(log, "wb") as out:
        proc = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
    if proc.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        tail = log.read_text(encoding="utf-8", errors="replace").strip().splitlines()[-5:]
        if proc.returncode < 0 or proc.returncode == 130:
            raise ShardKilled(f"{shard.name}: knowdemo ended by signal ({proc.returncode}): " + " | ".join(tail))
        raise ShardFailed(f"{shard.name}: knowdemo exited {proc.returncode}: " + " | ".join(tail))
    try:
        os.rename(tmp, final)
    except OSError:
        # another try of the same shard finished first: its folder holds the same bytes
        shutil.rmtree(tmp, ignore_errors=True)
        if not (final / "summary.json").is_file():
            raise
    summary = read_summary(final)
    return {"shard": shard.name, "verified": summary.get("verified", 0), "attempts": summary.get("attempts", 0), "reused": False}


def merge(binary: Path, shard_dirs: Sequence[Path], out: Path) -> None:
    """`knowdemo dataset merge SHARD... --out OUT`; raises ShardFailed with its message on an error."""
    cmd = [str(binary), "dataset", "merge", *map(str, shard_dirs), "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ShardFailed(f"merge failed (exit {proc.returncode}): {proc.stderr.strip()}")
    if proc.stdout.strip():
        print(proc.stdout.rstrip())


def run(
    task_dir: str | os.PathLike,
    budget: int,
    shard_size: int,
    out: str | os.PathLike,
    *,
    seed: int = 0,
    first: int = 0,
    address: str | None = None,
    num_cpus: int | None = None,
    jobs_per_shard: int = 1,
    binary: str | os.PathLike | None = None,
    extra_args: Sequence[str] = (),
    shards_dir: str | os.PathLike | None = None,
    max_retries: int = 3,
    runtime_env: dict | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Runs the shards of attempts `first..first+budget` on Ray and merges them into `out`.

    `address`: None starts a local Ray instance on this machine (`num_cpus` CPUs, default all);
    `"auto"` or `HOST:PORT` (or `ray://HOST:PORT`) joins a running cluster. Returns the merged summary.
    """
    import ray

    say = progress or (lambda line: print(line, file=sys.stderr, flush=True))
    task_dir = Path(task_dir).resolve()
    if not (task_dir / "knowledge.json").is_file():
        raise FileNotFoundError(f"{task_dir}: not a task folder (no knowledge.json)")
    out = Path(out).resolve()
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out}: exists and is not empty (the merged dataset is written there)")
    binary = find_binary(binary)
    shards = plan_shards(budget, shard_size, first)
    shards_dir = Path(shards_dir).resolve() if shards_dir else out.with_name(out.name + ".shards")
    shards_dir.mkdir(parents=True, exist_ok=True)
    if jobs_per_shard < 1:
        raise ValueError(f"--jobs-per-shard must be at least 1 (got {jobs_per_shard})")

    init = {"include_dashboard": False, "log_to_driver": False}
    if runtime_env:
        init["runtime_env"] = runtime_env
    if address is None:
        init["num_cpus"] = num_cpus or os.cpu_count() or 1
    else:
        init["address"] = address
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(**init)
    try:
        task = ray.remote(
            num_cpus=jobs_per_shard,
            max_retries=max_retries,
            retry_exceptions=[ShardKilled],
        )(run_shard)
        t0 = time.monotonic()
        pending = {
            task.remote(str(binary), str(task_dir), s, seed, str(shards_dir), jobs_per_shard, list(extra_args)): s
            for s in shards
        }
        done_shards = 0
        verified = 0
        attempts = 0
        say(f"{len(shards)} shard(s) of at most {shard_size} attempts ({budget} attempts, seed {seed}) into {shards_dir}")
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                pending.pop(ref)
                result = ray.get(ref)
                done_shards += 1
                verified += result["verified"]
                attempts += result["attempts"]
                note = " (already there)" if result["reused"] else ""
                say(
                    f"{done_shards}/{len(shards)} shards, {attempts}/{budget} attempts, "
                    f"{verified} verified, {time.monotonic() - t0:.0f} s: {result['shard']} done{note}"
                )
    finally:
        if started_here:
            ray.shutdown()
    # folders of tries whose worker died (the retry wrote the shard again)
    for leftover in shards_dir.glob(".shard_*"):
        if leftover.is_dir():
            shutil.rmtree(leftover, ignore_errors=True)
    merge(binary, [shards_dir / s.name for s in shards], out)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    say(f"merged {len(shards)} shard(s) into {out}: {summary.get('verified', 0)} verified of {summary.get('attempts', 0)} attempts")
    return summary
