"""The Ray driver on a real single-node Ray cluster started here, against the real `knowdemo` binary."""

import hashlib
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from knowdemo_ray import Shard, plan_shards, run  # noqa: E402
from knowdemo_ray.cli import main as cli_main, parse  # noqa: E402
from knowdemo_ray.driver import find_binary  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TASK = ROOT / "models" / "tasks" / "cup_in_drawer"
ARGS = ["--no-images"]


def hashes(dataset: Path) -> dict:
    """sha256 of every episode file and of the index: what must be equal byte for byte."""
    files = sorted(dataset.glob("episodes/*.mcap")) + [dataset / "index.jsonl"]
    return {str(f.relative_to(dataset)): hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


@pytest.fixture(scope="module")
def binary():
    return find_binary(None)


@pytest.fixture(scope="module")
def single(binary, tmp_path_factory):
    """One process over attempts 0..4: the reference the shards must reproduce."""
    out = tmp_path_factory.mktemp("single") / "ds"
    subprocess.run(
        [str(binary), "generate", str(TASK), "--attempts", "0..4", "--seed", "5", "--out", str(out), *ARGS],
        check=True,
        capture_output=True,
    )
    return hashes(out)


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_plan_shards_covers_the_budget_once():
    assert plan_shards(5, 2) == [Shard(0, 2), Shard(2, 4), Shard(4, 5)]
    assert plan_shards(4, 2, first=10) == [Shard(10, 12), Shard(12, 14)]
    with pytest.raises(ValueError, match="--shard-size"):
        plan_shards(4, 0)


def test_options_may_follow_the_task_and_only_what_follows_dashes_goes_to_generate():
    # the order docs/cluster.md shows: the task first, the driver's options after it
    args, extra = parse(["generate", "models/tasks/cup_in_drawer", "--budget", "40", "--shard-size", "10",
                         "--out", "out/x", "--seed", "7", "--", "--no-images", "--image-size", "96"])
    assert (args.task, args.budget, args.shard_size, args.out, args.seed) == (
        "models/tasks/cup_in_drawer", 40, 10, "out/x", 7)
    assert extra == ["--no-images", "--image-size", "96"]
    args, extra = parse(["generate", "--budget", "4", "--shard-size", "2", "--out", "o", "task"])
    assert (args.task, args.budget, extra) == ("task", 4, [])


def test_settings_the_driver_owns_are_refused_after_dashes(capsys):
    code = cli_main(["generate", "task", "--budget", "4", "--shard-size", "2", "--out", "o", "--", "--seed", "3"])
    assert code == 2
    assert "--seed is set by the driver" in capsys.readouterr().err


def test_two_shards_equal_the_single_process_run(cluster, binary, single, tmp_path):
    out = tmp_path / "merged"
    summary = run(TASK, 4, 2, out, seed=5, binary=binary, extra_args=ARGS, progress=lambda _: None)
    assert summary["attempts"] == 4
    assert hashes(out) == single
    assert sorted(p.name for p in (tmp_path / "merged.shards").iterdir() if not p.name.startswith(".")) == [
        "shard_000000_000002",
        "shard_000002_000004",
    ]


def _kill_first_shard_worker(stop: threading.Event, killed: list):
    """Kills the Ray worker process running the first `knowdemo generate` it sees (its parent)."""
    while not stop.is_set() and not killed:
        for pid in os.listdir("/proc"):
            if not pid.isdigit():
                continue
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
                stat = Path(f"/proc/{pid}/stat").read_text()
            except OSError:
                continue
            if len(cmd) > 2 and cmd[0].endswith(b"knowdemo") and cmd[1] == b"generate" and b"0..2" in cmd:
                ppid = int(stat.rsplit(")", 1)[1].split()[1])
                time.sleep(1.0)  # let it start writing
                os.kill(ppid, signal.SIGKILL)
                killed.append(ppid)
                return
        time.sleep(0.05)


def test_a_killed_worker_is_retried_and_the_result_is_unchanged(cluster, binary, single, tmp_path):
    stop, killed = threading.Event(), []
    killer = threading.Thread(target=_kill_first_shard_worker, args=(stop, killed))
    killer.start()
    try:
        out = tmp_path / "merged"
        run(TASK, 4, 2, out, seed=5, binary=binary, extra_args=ARGS, progress=lambda _: None)
    finally:
        stop.set()
        killer.join()
    assert killed, "the test never saw the shard's process to kill its worker"
    assert hashes(out) == single


def test_a_shard_that_fails_on_bad_input_is_reported(cluster, binary, tmp_path):
    from knowdemo_ray.driver import ShardFailed

    with pytest.raises(Exception) as err:
        run(TASK, 2, 2, tmp_path / "m", seed=5, binary=binary, extra_args=["--image-size", "0"], progress=lambda _: None)
    cause = getattr(err.value, "cause", err.value)
    assert isinstance(cause, ShardFailed)
    assert "exited 2" in str(cause)
    assert not (tmp_path / "m").exists()
