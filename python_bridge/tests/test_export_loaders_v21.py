"""The v2.1 export read by the real lerobot 0.3 ``LeRobotDataset``, offline.

Runs in the train venv with its lerobot 0.3.3 overlay first on the path (scripts/test does
``PYTHONPATH=.venv-train/lerobot-v21``). The dataset is written by the main venv's
``python -m knowdemo_bridge.export`` from a JSON + npz pair; its files are also compared with what
lerobot 0.3's own recorder writes for the same features.
"""

import json
import os
from importlib.metadata import version

os.environ["HF_HUB_OFFLINE"] = "1"

import numpy as np  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
import pytest  # noqa: E402

import export_fixtures as fx  # noqa: E402

assert version("lerobot") == "0.3.3", f"needs lerobot 0.3.3 (the train venv's v2.1 overlay), found {version('lerobot')}"

from lerobot.datasets.lerobot_dataset import CODEBASE_VERSION, LeRobotDataset  # noqa: E402

CAMERAS = fx.LOADER_CAMERAS
# The format the ``loader_export`` fixture (conftest.py) writes.
FORMAT = "v2.1"


@pytest.mark.parametrize("backend", ["torchcodec", "pyav"])
def test_lerobot_reads_every_frame_back(loader_export, loader_episodes, backend):
    assert CODEBASE_VERSION == "v2.1"
    ds = LeRobotDataset("knowdemo/synthetic", root=loader_export, video_backend=backend,
                        delta_timestamps=fx.action_chunk())
    fx.check_loaded(ds, loader_episodes, fx.ACTION_CHUNK, CAMERAS)
    state = np.concatenate([e["observation.state"] for e in loader_episodes])
    np.testing.assert_allclose(ds.meta.stats["observation.state"]["mean"], state.mean(axis=0), rtol=1e-5)


def test_files_match_lerobots_own_recorder(tmp_path, loader_episodes):
    ours, features, short = fx.recorder_case(tmp_path / "ours", loader_episodes, "v2.1")
    ref = LeRobotDataset.create("knowdemo/ref", fps=fx.FPS, features=features, root=tmp_path / "ref",
                                robot_type="panda")
    for episode in short:
        for frame in fx.recorder_frames(episode):
            ref.add_frame(frame, task=episode["task"])
        ref.save_episode()
    mine = json.loads((ours / "meta/info.json").read_text())
    theirs = json.loads((tmp_path / "ref/meta/info.json").read_text())
    for key in CAMERAS:
        # lerobot 0.3's recorder writes AV1 4:2:0; everything else about the stream is the same.
        for field, (ours_value, ref_value) in {"video.codec": ("h264", "av1"),
                                               "video.pix_fmt": ("yuv444p", "yuv420p")}.items():
            assert mine["features"][f"observation.images.{key}"]["info"].pop(field) == ours_value
            assert theirs["features"][f"observation.images.{key}"]["info"].pop(field) == ref_value
    assert mine == theirs
    for name in ("episodes.jsonl", "tasks.jsonl"):
        assert (ours / "meta" / name).read_text().splitlines() == (tmp_path / "ref/meta" / name).read_text().splitlines()
    ours_stats = [json.loads(x) for x in (ours / "meta/episodes_stats.jsonl").read_text().splitlines()]
    ref_stats = [json.loads(x) for x in (tmp_path / "ref/meta/episodes_stats.jsonl").read_text().splitlines()]
    for a, b in zip(ours_stats, ref_stats, strict=True):
        assert a["episode_index"] == b["episode_index"]
        assert {k: list(v) for k, v in a["stats"].items()} == {k: list(v) for k, v in b["stats"].items()}
        # lerobot 0.3 reduces float32 data in float32 (a constant column gets std ~4e-9); ours in float64.
        np.testing.assert_allclose(a["stats"]["action"]["std"], b["stats"]["action"]["std"], rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(a["stats"]["observation.images.wrist"]["std"],
                                   b["stats"]["observation.images.wrist"]["std"], rtol=1e-9)
    for e in range(2):
        rel = f"data/chunk-000/episode_{e:06d}.parquet"
        assert pq.read_schema(ours / rel).equals(pq.read_schema(tmp_path / "ref" / rel), check_metadata=True)
        assert pq.read_table(ours / rel).equals(pq.read_table(tmp_path / "ref" / rel))
