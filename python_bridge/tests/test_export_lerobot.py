"""Tests of the LeRobot writers' files as written (the real loaders read them in test_export_loaders_*)."""

import json
import pathlib
import sys

import av
import numpy as np
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import export_fixtures as fx  # noqa: E402
from knowdemo_bridge.export import DestinationNotEmpty, InputError, lerobot_writer, write_lerobot  # noqa: E402

LENGTHS = (12, 9)


@pytest.fixture(scope="module")
def episodes():
    return fx.lerobot_episodes(LENGTHS)


def decode(path) -> np.ndarray:
    with av.open(str(path)) as container:
        return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])


def test_v30_files_hold_every_frame_in_order(tmp_path, episodes):
    out = write_lerobot(tmp_path / "ds", fx.lerobot_dataset(), episodes, version="v3.0")
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (2, sum(LENGTHS), 2)
    assert info["features"]["observation.state"]["names"] == fx.STATE_NAMES
    assert info["features"]["observation.images.front"]["info"]["video.pix_fmt"] == "yuv444p"

    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    assert pq.ParquetFile(out / "data/chunk-000/file-000.parquet").metadata.num_row_groups == 2
    state = np.stack(data.column("observation.state").to_numpy(zero_copy_only=False))
    np.testing.assert_array_equal(state, np.concatenate([e["observation.state"] for e in episodes]))
    assert data.column("index").to_pylist() == list(range(sum(LENGTHS)))
    assert data.column("frame_index").to_pylist() == list(range(LENGTHS[0])) + list(range(LENGTHS[1]))
    np.testing.assert_allclose(data.column("timestamp").to_numpy()[LENGTHS[0] + 3], 0.3, atol=1e-7)
    assert data.column("verified").to_pylist() == [True] * LENGTHS[0] + [False] * LENGTHS[1]

    rows = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [r["tasks"] for r in rows] == [[fx.TASKS[0]], [fx.TASKS[1]]]
    assert [(r["dataset_from_index"], r["dataset_to_index"]) for r in rows] == [(0, 12), (12, 21)]
    assert rows[1]["videos/observation.images.front/from_timestamp"] == pytest.approx(1.2)
    assert rows[1]["stats/observation.state/count"] == [LENGTHS[1]]

    decoded = decode(out / "videos/observation.images.front/chunk-000/file-000.mp4")
    source = np.concatenate([e["observation.images.front"] for e in episodes])
    assert decoded.shape == source.shape
    assert min(fx.psnr(a, b) for a, b in zip(decoded, source, strict=True)) >= 35

    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert tasks.column("__index_level_0__").to_pylist() == fx.TASKS
    stats = json.loads((out / "meta/stats.json").read_text())
    assert stats["index"]["max"] == [sum(LENGTHS) - 1]
    assert np.array(stats["observation.images.front"]["mean"]).shape == (3, 1, 1)


def test_v21_files_one_per_episode(tmp_path, episodes):
    out = write_lerobot(tmp_path / "ds", fx.lerobot_dataset(), episodes, version="v2.1")
    info = json.loads((out / "meta/info.json").read_text())
    assert (info["codebase_version"], info["total_videos"], info["total_chunks"]) == ("v2.1", 2, 1)
    lines = [json.loads(x) for x in (out / "meta/episodes.jsonl").read_text().splitlines()]
    assert lines == [{"episode_index": 0, "tasks": [fx.TASKS[0]], "length": 12},
                     {"episode_index": 1, "tasks": [fx.TASKS[1]], "length": 9}]
    tasks = [json.loads(x) for x in (out / "meta/tasks.jsonl").read_text().splitlines()]
    assert tasks == [{"task_index": 0, "task": fx.TASKS[0]}, {"task_index": 1, "task": fx.TASKS[1]}]
    stats = [json.loads(x) for x in (out / "meta/episodes_stats.jsonl").read_text().splitlines()]
    assert stats[1]["stats"]["frame_index"]["max"] == [8] and "q01" not in stats[1]["stats"]["frame_index"]
    second = pq.read_table(out / "data/chunk-000/episode_000001.parquet")
    assert second.column("index").to_pylist() == list(range(12, 21))
    meta = json.loads(pq.read_schema(out / "data/chunk-000/episode_000001.parquet").metadata[b"huggingface"])
    assert meta["info"]["features"]["action"]["_type"] == "Sequence"
    video = decode(out / "videos/chunk-000/observation.images.front/episode_000001.mp4")
    assert video.shape[0] == 9
    assert not (out / "meta/stats.json").exists()


def test_refuses_a_non_empty_destination_and_keeps_it(tmp_path, episodes):
    dest = tmp_path / "ds"
    dest.mkdir()
    (dest / "keep.txt").write_text("x")
    with pytest.raises(DestinationNotEmpty):
        write_lerobot(dest, fx.lerobot_dataset(), episodes)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
    assert [p.name for p in dest.iterdir()] == ["keep.txt"]


def test_an_empty_destination_folder_is_filled(tmp_path, episodes):
    dest = tmp_path / "ds"
    dest.mkdir()
    write_lerobot(dest, fx.lerobot_dataset(), episodes[:1])
    assert (dest / "meta/info.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_a_bad_episode_leaves_nothing_behind(tmp_path, episodes):
    bad = dict(episodes[1])
    bad["action"] = bad["action"][:, :7]
    with pytest.raises(InputError, match=r"episodes\[1\]\.action: must have shape \[9, 8\]"):
        write_lerobot(tmp_path / "ds", fx.lerobot_dataset(), [episodes[0], bad])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda e: e.pop("verified"), r"missing keys \['verified'\]"),
        (lambda e: e.update(extra=np.zeros(12)), r"unknown keys \['extra'\]"),
        (lambda e: e.update({"observation.images.front": e["observation.images.front"][:, :, :, :1]}), "uint8"),
        (lambda e: e.update(subtask_index=np.full(12, 9)), "must index dataset.subtasks"),
        (lambda e: e.update(task=""), "task: must be a non-empty string"),
    ],
)
def test_input_errors_name_the_key(tmp_path, episodes, change, message):
    episode = dict(episodes[0])
    change(episode)
    writer = lerobot_writer(tmp_path / "ds", fx.lerobot_dataset())
    with pytest.raises(InputError, match=message):
        writer.add_episode(episode)
    assert list(tmp_path.iterdir()) == []


def test_dataset_errors(tmp_path):
    dataset = fx.lerobot_dataset()
    dataset["labels"] = ["action_chunk"]
    with pytest.raises(InputError, match="must not start with 'observation.' or 'action'"):
        lerobot_writer(tmp_path / "ds", dataset)
    with pytest.raises(InputError, match="version"):
        lerobot_writer(tmp_path / "ds", fx.lerobot_dataset(), version="v2.0")
    assert list(tmp_path.iterdir()) == []


def test_a_seven_entry_eef_delta_action_is_stored_as_given(tmp_path, episodes):
    dataset = fx.lerobot_dataset(cameras=())
    dataset["action_names"] = ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper_command"]
    episode = {k: v for k, v in episodes[0].items() if not k.startswith("observation.images.")}
    episode["action"] = np.linspace(-1, 1, 12 * 7, dtype=np.float32).reshape(12, 7)
    out = write_lerobot(tmp_path / "ds", dataset, [episode])
    info = json.loads((out / "meta/info.json").read_text())
    assert info["features"]["action"]["shape"] == [7] and info["video_path"] is None
    action = pq.read_table(out / "data/chunk-000/file-000.parquet").column("action").to_pylist()
    np.testing.assert_array_equal(np.array(action, dtype=np.float32), episode["action"])


def test_cli_reads_the_file_pair_and_exits_2_on_bad_input(tmp_path, episodes):
    run = fx.export_with_cli(tmp_path, "lerobot", fx.lerobot_dataset(), episodes, tmp_path / "ds", "--format", "v2.1")
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert (summary["episodes"], summary["frames"]) == (2, 21)
    assert json.loads((tmp_path / "ds/meta/info.json").read_text())["codebase_version"] == "v2.1"
    again = fx.export_with_cli(tmp_path, "lerobot", fx.lerobot_dataset(), episodes, tmp_path / "ds")
    assert again.returncode == 2 and "destination is not empty" in again.stderr
    broken = dict(episodes[0])
    broken.pop("mode_index")
    bad = fx.export_with_cli(tmp_path, "lerobot", fx.lerobot_dataset(), [broken], tmp_path / "ds2")
    assert bad.returncode == 2 and "missing keys ['mode_index']" in bad.stderr
    assert not (tmp_path / "ds2").exists()
