"""robomimic HDF5 (what robomimic trains from and MimicGen generates from), written from plain arrays.

Layout, as robomimic's and MimicGen's own tools write it::

    data                       attrs: total (frames in all demos), env_args (JSON string)
    data/demo_N                attrs: num_samples (frames of the demo)
    data/demo_N/actions        [T, A] float
    data/demo_N/states         [T, S] float (the simulator state per frame)
    data/demo_N/rewards        [T] float
    data/demo_N/dones          [T] int
    data/demo_N/obs/<name>     [T, ...] per observation key (images uint8 [T, H, W, 3])
    data/demo_N/next_obs/...   only when asked for (robomimic's hdf5_load_next_obs; MimicGen writes none)
    data/demo_N/datagen_info   MimicGen's source-demo annotation, attrs env_interface_name/_type:
        eef_pose [T, 4, 4], target_pose [T, 4, 4], gripper_action [T, G],
        object_poses/<object> [T, 4, 4], subtask_term_signals/<signal> [T] (0 until the subtask is done, then 1)
    mask/train, mask/valid     demo names ("demo_N") of each split, as fixed-length byte strings

Demos are numbered from 0 in input order. Observations and ``datagen_info`` arrays are stored as given
(dtypes kept), observations gzip-compressed as MimicGen stores them.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import h5py
import numpy as np

from .atomic import StagedFile, StagedWriter, feed
from .errors import InputError

SPLITS = ("train", "valid")
# gzip level of the obs datasets (1: fastest; MimicGen uses h5py's default, 4).
OBS_GZIP_LEVEL = 1
POSE_KEYS = ("eef_pose", "target_pose")


def _check_dataset(dataset: Mapping) -> dict:
    env_args = dataset.get("env_args")
    if not isinstance(env_args, Mapping):
        raise InputError("dataset.env_args", "must be an object (robomimic's env meta: env_name, type, env_kwargs)")
    for key in ("env_name", "type", "env_kwargs"):
        if key not in env_args:
            raise InputError("dataset.env_args", f"missing {key!r}")
    known = {"env_args", "env_interface_name", "env_interface_type", "next_obs"}
    unknown = sorted(set(dataset) - known)
    if unknown:
        raise InputError("dataset", f"unknown keys {unknown}; known: {sorted(known)}")
    for key in ("env_interface_name", "env_interface_type"):
        if key in dataset and not isinstance(dataset[key], str):
            raise InputError(f"dataset.{key}", "must be a string")
    return dict(dataset)


def _rows(where: str, value, length: int | None, ndim: int | None = None) -> np.ndarray:
    array = np.asarray(value)
    if array.ndim == 0:
        raise InputError(where, "must have one row per frame")
    if length is not None and array.shape[0] != length:
        raise InputError(where, f"has {array.shape[0]} frames, actions has {length}")
    if ndim is not None and array.ndim != ndim:
        raise InputError(where, f"must have {ndim} dimensions, got shape {list(array.shape)}")
    if array.dtype.kind not in "biuf":
        raise InputError(where, f"must be numeric or bool, got {array.dtype}")
    return array


def _named_arrays(where: str, value, length: int) -> dict[str, np.ndarray]:
    if not isinstance(value, Mapping) or not value:
        raise InputError(where, "must be a non-empty map of name -> array")
    out = {}
    for name, array in value.items():
        if not isinstance(name, str) or not name or "/" in name:
            raise InputError(where, f"name {name!r} must be a non-empty string without '/'")
        out[name] = _rows(f"{where}.{name}", array, length)
    return out


def _check_episode(episode: Mapping, where: str) -> dict:
    known = {"split", "obs", "actions", "states", "rewards", "dones", "datagen_info"}
    unknown = sorted(set(episode) - known)
    if unknown:
        raise InputError(where, f"unknown keys {unknown}; known: {sorted(known)}")
    split = episode.get("split", "train")
    if split not in SPLITS:
        raise InputError(f"{where}.split", f"must be one of {list(SPLITS)}, got {split!r}")
    for key in ("obs", "actions", "states", "rewards", "dones"):
        if key not in episode:
            raise InputError(where, f"missing {key!r}")
    actions = _rows(f"{where}.actions", episode["actions"], None, 2)
    length = actions.shape[0]
    if length < 1:
        raise InputError(f"{where}.actions", "has no frames")
    out = {
        "split": split,
        "actions": actions,
        "states": _rows(f"{where}.states", episode["states"], length, 2),
        "rewards": _rows(f"{where}.rewards", episode["rewards"], length, 1),
        "dones": _rows(f"{where}.dones", episode["dones"], length, 1).astype(np.int64),
        "obs": _named_arrays(f"{where}.obs", episode["obs"], length),
    }
    info = episode.get("datagen_info")
    if info is not None:
        w = f"{where}.datagen_info"
        if not isinstance(info, Mapping):
            raise InputError(w, "must be an object")
        needed = {"eef_pose", "target_pose", "gripper_action", "object_poses", "subtask_term_signals"}
        if set(info) != needed:
            raise InputError(w, f"must have exactly the keys {sorted(needed)}, got {sorted(info)}")
        checked = {key: _rows(f"{w}.{key}", info[key], length) for key in (*POSE_KEYS, "gripper_action")}
        checked["object_poses"] = _named_arrays(f"{w}.object_poses", info["object_poses"], length)
        checked["subtask_term_signals"] = _named_arrays(
            f"{w}.subtask_term_signals", info["subtask_term_signals"], length
        )
        for key, pose in [(k, checked[k]) for k in POSE_KEYS] + [
            (f"object_poses.{k}", v) for k, v in checked["object_poses"].items()
        ]:
            if pose.shape[1:] != (4, 4):
                raise InputError(f"{w}.{key}", f"must be [T, 4, 4] poses, got {list(pose.shape)}")
        if checked["gripper_action"].ndim != 2:
            raise InputError(f"{w}.gripper_action", "must be [T, G]")
        for key, signal in checked["subtask_term_signals"].items():
            if signal.ndim != 1 or not np.all((signal == 0) | (signal == 1)):
                raise InputError(f"{w}.subtask_term_signals.{key}", "must be [T] of 0 and 1")
        out["datagen_info"] = checked
    return out


class RobomimicWriter(StagedWriter):
    """Writes one robomimic HDF5 file, one ``add_episode`` at a time, then ``finish``."""

    def __init__(self, out_file: str | os.PathLike, dataset: Mapping) -> None:
        self.dataset = _check_dataset(dataset)
        super().__init__(StagedFile(out_file))
        try:
            self._file = h5py.File(self._stage.path, "w")
        except BaseException:
            self._stage.abort()
            raise
        self._data = self._file.create_group("data")
        self.splits: dict[str, list[str]] = {split: [] for split in SPLITS}
        self.total = 0
        self._obs_shapes: dict[str, tuple] | None = None

    def _write_episode(self, episode: Mapping) -> str:
        """Writes one demo; returns its name ``demo_N``."""
        number = sum(len(v) for v in self.splits.values())
        name = f"demo_{number}"
        ep = _check_episode(episode, f"episodes[{number}]")
        shapes = {key: (value.dtype, value.shape[1:]) for key, value in ep["obs"].items()}
        if self._obs_shapes is None:
            self._obs_shapes = shapes
        elif shapes != self._obs_shapes:
            raise InputError(f"{name}.obs", f"keys/shapes {shapes} differ from demo_0's {self._obs_shapes}")
        group = self._data.create_group(name)
        for key in ("actions", "states", "rewards", "dones"):
            group.create_dataset(key, data=ep[key])
        obs_groups = ["obs", "next_obs"] if self.dataset.get("next_obs", False) else ["obs"]
        for obs_group in obs_groups:
            for key, value in ep["obs"].items():
                data = value if obs_group == "obs" else np.concatenate([value[1:], value[-1:]])
                group.create_dataset(f"{obs_group}/{key}", data=data, compression="gzip",
                                     compression_opts=OBS_GZIP_LEVEL)
        info = ep.get("datagen_info")
        if info is not None:
            for key in (*POSE_KEYS, "gripper_action"):
                group.create_dataset(f"datagen_info/{key}", data=info[key])
            for sub in ("object_poses", "subtask_term_signals"):
                for key, value in info[sub].items():
                    group.create_dataset(f"datagen_info/{sub}/{key}", data=value)
            for attr in ("env_interface_name", "env_interface_type"):
                if attr in self.dataset:
                    group["datagen_info"].attrs[attr] = self.dataset[attr]
        length = int(ep["actions"].shape[0])
        group.attrs["num_samples"] = length
        self.total += length
        self.splits[ep["split"]].append(name)
        return name

    def _complete(self) -> None:
        if self.total == 0:
            raise InputError("episodes", "no episode was given")
        self._data.attrs["total"] = self.total
        self._data.attrs["env_args"] = json.dumps(self.dataset["env_args"], indent=4)
        for split, names in self.splits.items():
            self._file.create_dataset(f"mask/{split}", data=np.array(names, dtype="S"))
        self._file.close()

    def _release(self) -> None:
        self._file.close()


def write_robomimic(out_file: str | os.PathLike, dataset: Mapping, episodes: Iterable[Mapping]) -> Path:
    """Writes a robomimic HDF5 file of ``episodes`` to ``out_file`` (atomic; refuses a non-empty file)."""
    return feed(RobomimicWriter(out_file, dataset), episodes)
