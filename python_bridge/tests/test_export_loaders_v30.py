"""The v3.0 export read by the real lerobot 0.4 ``LeRobotDataset``, offline (train venv, scripts/setup-train).

The dataset is written by the main venv's ``python -m knowdemo_bridge.export`` from a JSON + npz pair, as
the Rust side hands it over. Also: the files match what lerobot's own recorder writes for the same
features, our statistics match lerobot's functions, and lerobot's v2.1 -> v3.0 converter takes the v2.1
export.
"""

import json
import os
import shutil
from importlib.metadata import version

os.environ["HF_HUB_OFFLINE"] = "1"

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

import export_fixtures as fx  # noqa: E402

assert version("lerobot").startswith("0.4."), f"needs lerobot 0.4 (the train venv), found {version('lerobot')}"

from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402
from lerobot.datasets.utils import flatten_dict  # noqa: E402
from lerobot.datasets.v30.convert_dataset_v21_to_v30 import convert_dataset  # noqa: E402

CAMERAS = fx.LOADER_CAMERAS
# The format the ``loader_export`` fixture (conftest.py) writes.
FORMAT = "v3.0"


@pytest.mark.parametrize("backend", ["torchcodec", "pyav"])
def test_lerobot_reads_every_frame_back(loader_export, loader_episodes, backend):
    ds = LeRobotDataset("knowdemo/synthetic", root=loader_export, video_backend=backend,
                        delta_timestamps=fx.action_chunk())
    assert ds.meta.info["codebase_version"] == "v3.0"
    fx.check_loaded(ds, loader_episodes, fx.ACTION_CHUNK, CAMERAS, subtasks=True)


def test_statistics_match_lerobots_own(loader_export, loader_episodes, tmp_path):
    ds = LeRobotDataset("knowdemo/synthetic", root=loader_export)
    rows = pq.read_table(loader_export / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    ours_per_episode = []
    for e, episode in enumerate(loader_episodes):
        buffer = {k: v for k, v in episode.items() if k != "task"}
        length = buffer["observation.state"].shape[0]
        for key in fx.lerobot_dataset(CAMERAS)["cameras"]:
            paths = []
            for t, frame in enumerate(episode[f"observation.images.{key}"]):
                path = tmp_path / f"{e}_{key}_{t:04d}.png"
                Image.fromarray(frame).save(path)
                paths.append(str(path))
            buffer[f"observation.images.{key}"] = paths
        buffer.update(timestamp=np.arange(length) / fx.FPS, frame_index=np.arange(length),
                      episode_index=np.full(length, e), index=np.arange(length) + rows[e]["dataset_from_index"],
                      task_index=np.full(length, rows[e]["tasks"][0] != fx.TASKS[0]))
        theirs = compute_episode_stats(buffer, ds.features)
        ours = {key: {name: np.array(rows[e][f"stats/{key}/{name}"]) for name in stats}
                for key, stats in theirs.items()}
        ours_per_episode.append(ours)
        assert set(ours) == set(theirs)
        for key, stats in theirs.items():
            assert set(ours[key]) == set(stats), key
            for name, value in stats.items():
                mine = ours[key][name]
                assert mine.shape == np.asarray(value).shape, (key, name)
                if name == "std" and key.startswith("observation.images."):
                    # lerobot 0.4 squares uint8 pixels in uint8 (wraps): ours is the true deviation.
                    continue
                # lerobot accumulates float32 data in float32; ours in float64.
                span = float(np.max(np.abs(stats["max"]))) + 1.0
                np.testing.assert_allclose(mine.astype(np.float64), np.asarray(value, dtype=np.float64),
                                           rtol=1e-5, atol=1e-5 * span, err_msg=f"{key}/{name}")
    expected = aggregate_stats(ours_per_episode)
    for key, stats in expected.items():
        for name, value in stats.items():
            np.testing.assert_allclose(ds.meta.stats[key][name], value, rtol=1e-9, err_msg=f"{key}/{name}")


def schema(path):
    s = pq.read_schema(path)
    meta = {k.decode(): json.loads(v) for k, v in (s.metadata or {}).items()}
    if "huggingface" in meta:
        meta["huggingface"].pop("fingerprint", None)
    return [(f.name, str(f.type)) for f in s if f.name != "__index_level_0__"], meta.get("huggingface")


def test_files_match_lerobots_own_recorder(tmp_path, loader_episodes):
    ours, features, short = fx.recorder_case(tmp_path / "ours", loader_episodes, "v3.0")
    ref = LeRobotDataset.create("knowdemo/ref", fps=fx.FPS, features=features, root=tmp_path / "ref",
                                robot_type="panda", vcodec="h264")
    for episode in short:
        for frame in fx.recorder_frames(episode):
            ref.add_frame({**frame, "task": episode["task"]})
        ref.save_episode()
    ref.finalize()
    mine = json.loads((ours / "meta/info.json").read_text())
    theirs = json.loads((tmp_path / "ref/meta/info.json").read_text())
    for key in CAMERAS:
        # lerobot's recorder can only write 4:2:0; everything else about the stream is the same.
        assert mine["features"][f"observation.images.{key}"]["info"].pop("video.pix_fmt") == "yuv444p"
        assert theirs["features"][f"observation.images.{key}"]["info"].pop("video.pix_fmt") == "yuv420p"
    assert mine == theirs
    for rel in ("data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet"):
        assert schema(ours / rel) == schema(tmp_path / "ref" / rel), rel
    pd.testing.assert_frame_equal(pd.read_parquet(ours / "meta/tasks.parquet"),
                                  pd.read_parquet(tmp_path / "ref/meta/tasks.parquet"), check_index_type=False)
    our_stats = json.loads((ours / "meta/stats.json").read_text())
    ref_stats = json.loads((tmp_path / "ref/meta/stats.json").read_text())
    assert {k: sorted(v) for k, v in our_stats.items()} == {k: sorted(v) for k, v in ref_stats.items()}
    assert flatten_dict(our_stats).keys() == flatten_dict(ref_stats).keys()


def test_lerobots_converter_takes_the_v21_export(tmp_path, loader_episodes):
    root = tmp_path / "knowdemo" / "synthetic"
    run = fx.export_with_cli(tmp_path, "lerobot", fx.lerobot_dataset(CAMERAS), loader_episodes, root, "--format", "v2.1")
    assert run.returncode == 0, run.stderr
    convert_dataset("knowdemo/synthetic", root=tmp_path, push_to_hub=False)
    ds = LeRobotDataset("knowdemo/synthetic", root=root, video_backend="torchcodec",
                        delta_timestamps=fx.action_chunk())
    assert ds.meta.info["codebase_version"] == "v3.0"
    fx.check_loaded(ds, loader_episodes, fx.ACTION_CHUNK, CAMERAS)
    shutil.rmtree(tmp_path / "knowdemo")
