"""Checks a robomimic HDF5 file written by ``knowdemo export robomimic`` against robomimic's and MimicGen's
layout with h5py: ``data`` attrs ``total`` and ``env_args``, ``data/demo_N/{obs/*, actions, states, rewards,
dones}`` with one row per frame, ``mask/train`` and ``mask/valid`` covering every demo once, and MimicGen's
``datagen_info`` (4x4 poses, 0/1 subtask signals that end at 1).

``python robomimic_layout.py FILE`` prints one JSON summary line; the Rust test ``tests/export_cli.rs``
runs it in the main venv (h5py).
"""

import json
import sys

import h5py
import numpy as np

OBS = {"robot0_joint_pos": (7,), "robot0_gripper_qpos": (2,), "robot0_eef_pos": (3,), "robot0_eef_quat": (4,)}


def check(path: str) -> dict:
    with h5py.File(path, "r") as f:
        data = f["data"]
        env_args = json.loads(data.attrs["env_args"])
        assert {"env_name", "type", "env_kwargs"} <= set(env_args), env_args
        demos = sorted(data.keys(), key=lambda name: int(name.split("_")[1]))
        masks = {split: [x.decode() for x in f[f"mask/{split}"][:]] for split in ("train", "valid")}
        assert sorted(masks["train"] + masks["valid"], key=lambda n: int(n.split("_")[1])) == demos
        total = 0
        for name in demos:
            demo = data[name]
            t = demo["actions"].shape[0]
            assert demo.attrs["num_samples"] == t
            total += t
            assert demo["actions"].shape == (t, 7)
            assert np.all(np.isin(demo["actions"][:, 6], (-1.0, 1.0)))
            for key in ("states", "rewards", "dones"):
                assert demo[key].shape[0] == t, key
            assert demo["dones"][-1] == 1 and demo["rewards"][-1] == 1
            for key, shape in OBS.items():
                assert demo[f"obs/{key}"].shape == (t, *shape), key
            images = [k for k in demo["obs"] if k.endswith("_image")]
            for key in images:
                assert demo[f"obs/{key}"].dtype == np.uint8 and demo[f"obs/{key}"].shape[3] == 3
            np.testing.assert_allclose(demo["states"][:, :7], demo["obs/robot0_joint_pos"][:])
            info = demo["datagen_info"]
            assert info["eef_pose"].shape == info["target_pose"].shape == (t, 4, 4)
            np.testing.assert_allclose(info["eef_pose"][:, :3, 3], demo["obs/robot0_eef_pos"][:])
            assert info["gripper_action"].shape == (t, 1)
            assert len(info["object_poses"]) > 0
            for key in info["object_poses"]:
                assert info[f"object_poses/{key}"].shape == (t, 4, 4)
            signals = info["subtask_term_signals"]
            assert len(signals) > 0
            for key in signals:
                s = signals[key][:]
                assert s.shape == (t,) and s[-1] == 1 and np.all(np.diff(s) >= 0), key
        assert data.attrs["total"] == total
        return {"demos": len(demos), "frames": total, "images": images, "env_name": env_args["env_name"]}


if __name__ == "__main__":
    print(json.dumps(check(sys.argv[1])))
