"""Tests of the robomimic HDF5 writer: the file read back with h5py against robomimic's and MimicGen's layout."""

import json
import pathlib
import subprocess
import sys

import h5py
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import export_fixtures as fx  # noqa: E402
from knowdemo_bridge.export import DestinationNotEmpty, InputError, RobomimicWriter, write_robomimic  # noqa: E402
from knowdemo_bridge.export.files import write_files  # noqa: E402

ENV_ARGS = {"env_name": "cup_in_drawer", "type": 4, "env_kwargs": {"fps": 10, "simulator": "drake"}}
DATASET = {"env_args": ENV_ARGS, "env_interface_name": "Knowdemo_CupInDrawer", "env_interface_type": "knowdemo"}


def pose_track(length: int, offset: float) -> np.ndarray:
    poses = np.tile(np.eye(4), (length, 1, 1))
    poses[:, :3, 3] = np.linspace(0, 0.3, length)[:, None] + offset
    return poses


def demo(e: int, length: int, split: str = "train") -> dict:
    lerobot = fx.lerobot_episode(e, length)
    grasped = (np.arange(length) >= length // 2).astype(np.int64)
    return {
        "split": split,
        "obs": {
            "robot0_joint_pos": lerobot["observation.state"][:, :7].astype(np.float64),
            "robot0_gripper_qpos": np.repeat(lerobot["observation.state"][:, 7:] / 2, 2, axis=1),
            "agentview_image": lerobot["observation.images.front"],
        },
        "actions": lerobot["action"].astype(np.float64),
        "states": np.concatenate([lerobot["observation.state"], np.zeros((length, 5))], axis=1),
        "rewards": (np.arange(length) == length - 1).astype(np.float64),
        "dones": np.arange(length) == length - 1,
        "datagen_info": {
            "eef_pose": pose_track(length, 0.0),
            "target_pose": pose_track(length, 0.01),
            "gripper_action": lerobot["action"][:, 7:].astype(np.float64),
            "object_poses": {"cup": pose_track(length, 0.5), "drawer": pose_track(length, 1.0)},
            "subtask_term_signals": {"grasp": grasped},
        },
    }


@pytest.fixture(scope="module")
def demos():
    return [demo(0, 12), demo(1, 9, "valid"), demo(2, 7)]


def test_the_file_has_robomimics_layout(tmp_path, demos):
    out = write_robomimic(tmp_path / "demo.hdf5", DATASET, demos)
    with h5py.File(out, "r") as f:
        assert sorted(f.keys()) == ["data", "mask"]
        data = f["data"]
        assert data.attrs["total"] == 28
        assert json.loads(data.attrs["env_args"]) == ENV_ARGS
        assert sorted(data.keys()) == ["demo_0", "demo_1", "demo_2"]
        assert [x.decode() for x in f["mask/train"][:]] == ["demo_0", "demo_2"]
        assert [x.decode() for x in f["mask/valid"][:]] == ["demo_1"]
        d1 = data["demo_1"]
        assert d1.attrs["num_samples"] == 9
        assert sorted(d1.keys()) == ["actions", "datagen_info", "dones", "obs", "rewards", "states"]
        np.testing.assert_array_equal(d1["actions"][:], demos[1]["actions"])
        assert d1["dones"].dtype == np.int64 and d1["dones"][:].tolist() == [0] * 8 + [1]
        assert d1["states"].shape == (9, 13)
        image = d1["obs/agentview_image"]
        assert image.dtype == np.uint8 and image.compression == "gzip"
        np.testing.assert_array_equal(image[:], demos[1]["obs"]["agentview_image"])
        np.testing.assert_array_equal(d1["obs/robot0_joint_pos"][:], demos[1]["obs"]["robot0_joint_pos"])
        info = d1["datagen_info"]
        assert info.attrs["env_interface_name"] == "Knowdemo_CupInDrawer"
        assert info.attrs["env_interface_type"] == "knowdemo"
        assert sorted(info.keys()) == ["eef_pose", "gripper_action", "object_poses", "subtask_term_signals",
                                       "target_pose"]
        assert info["eef_pose"].shape == (9, 4, 4) and info["gripper_action"].shape == (9, 1)
        assert sorted(info["object_poses"].keys()) == ["cup", "drawer"]
        np.testing.assert_array_equal(info["object_poses/cup"][:], demos[1]["datagen_info"]["object_poses"]["cup"])
        assert info["subtask_term_signals/grasp"][:].tolist() == [0] * 4 + [1] * 5
        assert "next_obs" not in d1


def test_mimicgens_subtask_parsing_finds_the_boundary(tmp_path, demos):
    # MimicGen's parse_source_dataset: a subtask ends at the first 0 -> 1 step of its signal.
    out = write_robomimic(tmp_path / "demo.hdf5", DATASET, demos)
    with h5py.File(out, "r") as f:
        signal = f["data/demo_0/datagen_info/subtask_term_signals/grasp"][:]
    end = next(int(i) + 1 for i in np.diff(signal).nonzero()[0])
    assert end == 6


def test_next_obs_on_request_is_obs_one_frame_on(tmp_path, demos):
    out = write_robomimic(tmp_path / "demo.hdf5", {**DATASET, "next_obs": True}, demos[:1])
    with h5py.File(out, "r") as f:
        obs, nxt = f["data/demo_0/obs/robot0_joint_pos"][:], f["data/demo_0/next_obs/robot0_joint_pos"][:]
    np.testing.assert_array_equal(nxt[:-1], obs[1:])
    np.testing.assert_array_equal(nxt[-1], obs[-1])


def test_refuses_a_non_empty_file_and_cleans_up_on_bad_input(tmp_path, demos):
    dest = tmp_path / "demo.hdf5"
    dest.write_bytes(b"old")
    with pytest.raises(DestinationNotEmpty):
        write_robomimic(dest, DATASET, demos)
    assert dest.read_bytes() == b"old"
    bad = demo(1, 9)
    bad["datagen_info"]["subtask_term_signals"]["grasp"] = np.full(9, 2)
    with pytest.raises(InputError, match=r"episodes\[1\]\.datagen_info\.subtask_term_signals\.grasp"):
        write_robomimic(tmp_path / "other.hdf5", DATASET, [demos[0], bad])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo.hdf5"]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("states"), "missing 'states'"),
        (lambda d: d.update(rewards=np.zeros(3)), r"rewards: has 3 frames, actions has 9"),
        (lambda d: d["obs"].pop("agentview_image"), "differ from demo_0"),
        (lambda d: d.update(split="test"), "split: must be one of"),
        (lambda d: d["datagen_info"].pop("target_pose"), "must have exactly the keys"),
    ],
)
def test_input_errors_name_the_key(tmp_path, demos, change, message):
    writer = RobomimicWriter(tmp_path / "demo.hdf5", DATASET)
    writer.add_episode(demos[0])
    bad = demo(1, 9)
    change(bad)
    with pytest.raises(InputError, match=message):
        writer.add_episode(bad)
    assert list(tmp_path.iterdir()) == []


def test_cli_writes_the_file_from_the_file_pair(tmp_path, demos):
    write_files(tmp_path / "in.json", tmp_path / "in.npz", DATASET, demos)
    run = subprocess.run(
        [fx.writer_python(), "-m", "knowdemo_bridge.export", "robomimic", "--input", str(tmp_path / "in.json"),
         "--arrays", str(tmp_path / "in.npz"), "--out", str(tmp_path / "demo.hdf5")],
        capture_output=True, text=True, check=False, cwd=fx.ROOT / "python_bridge",
    )
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["frames"] == 28
    with h5py.File(tmp_path / "demo.hdf5", "r") as f:
        np.testing.assert_array_equal(
            f["data/demo_2/datagen_info/object_poses/drawer"][:], demos[2]["datagen_info"]["object_poses"]["drawer"]
        )
        assert [x.decode() for x in f["mask/valid"][:]] == ["demo_1"]
