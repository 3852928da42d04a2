"""Dataset writers: LeRobotDataset v3.0 and v2.1, and robomimic HDF5, from episodes of plain arrays.

The writers read no knowdemo files: the caller (Rust's ``knowdemo export``) reads the MCAP episodes and
hands each episode over as a dict of numpy arrays, through the embedded bridge or as a JSON + ``.npz``
file pair (``python -m knowdemo_bridge.export``, see ``files``). Every export is atomic: it is built in a
temporary sibling of the destination and renamed at the end; a destination that exists and is not empty
is refused (``DestinationNotEmpty``); input that breaks the layout below raises ``InputError`` naming the
episode and key, and leaves nothing behind.

Streaming use (one episode in memory at a time)::

    writer = lerobot_writer(out_dir, dataset, version="v3.0")   # or "v2.1"; RobomimicWriter(out_file, dataset)
    for episode in episodes:
        writer.add_episode(episode)     # -> episode index (LeRobot) or demo name "demo_N" (robomimic)
    writer.finish()                     # -> the destination Path; writer.abort() drops everything

or at once: ``write_lerobot(out_dir, dataset, episodes, version="v3.0")``, ``write_robomimic(out_file,
dataset, episodes)``. Any error, in ``add_episode`` or ``finish``, aborts the whole export before it is
raised.

LeRobot input (both versions)
-----------------------------
``dataset`` (JSON-like dict)::

    fps            int > 0, frames per second of every episode (frame i is at i / fps seconds: the caller
                   resamples to this rate; the writer stores no other timestamps)
    robot_type     str, e.g. "panda"
    state_names    [str] * S, names of observation.state's entries (e.g. 7 joints + "gripper_width")
    action_names   [str] * A, names of action's entries (8 for joint positions + gripper, 7 for eef_delta)
    environment_state_names
                   [str] * E, optional: names of observation.environment_state's entries (object poses,
                   e.g. "cup.x" ... "cup.qw"); when given, every episode has that column
    cameras        [str], optional: camera names; camera C gives the feature observation.images.C
    labels         [str], optional: extra per-frame columns (e.g. subtask_index, mode_index, verified);
                   no "observation." or "action" prefix, no "/", not a default column
    subtasks       [str], optional: the names subtask_index indexes (v3.0 writes meta/subtasks.parquet,
                   which lerobot 0.4 turns into item["subtask"]; v2.1 keeps only the indices)
    video          {codec, pix_fmt, crf, gop, preset}, optional: see ``video.VideoSettings``

``episode`` (dict), T frames (T >= 1)::

    task                         str, the instruction; tasks are numbered in order of first appearance
    observation.state            [T, S] float (stored float32), units as the names say (rad, m)
    observation.environment_state
                                 [T, E] float (stored float32), when dataset.environment_state_names is given
    action                       [T, A] float (stored float32), taken as given
    observation.images.<camera>  [T, H, W, 3] uint8 RGB, H and W even, the same for every episode
    <label>                      [T] bool, integer (stored int64) or float (stored float32)

The writer adds ``timestamp`` (frame_index / fps, float32), ``frame_index``, ``episode_index`` (input
order from 0), ``index`` (frame number in the dataset) and ``task_index``, computes per-episode and
dataset statistics, and encodes each camera as MP4 (``video``).

robomimic input
---------------
``dataset``::

    env_args            {env_name, type, env_kwargs}: robomimic's env meta, stored as JSON in data.attrs
    env_interface_name  str, optional: MimicGen's env interface class (datagen_info attrs)
    env_interface_type  str, optional: MimicGen's env interface type (datagen_info attrs)
    next_obs            bool, optional (default false): also write next_obs (obs shifted by one frame,
                        the last repeated), for robomimic configs with hdf5_load_next_obs

``episode``, T frames::

    split          "train" (default) or "valid": which mask lists the demo
    obs            {name: [T, ...] array}, the same names, dtypes and shapes in every episode
    actions        [T, A] float
    states         [T, S] float, simulator state per frame
    rewards        [T] float
    dones          [T] int or bool (stored int64)
    datagen_info   optional, MimicGen's annotation: {eef_pose [T, 4, 4], target_pose [T, 4, 4],
                   gripper_action [T, G], object_poses {object: [T, 4, 4]},
                   subtask_term_signals {signal: [T] 0/1}}; poses are 4x4 homogeneous world-frame
                   transforms (metres)
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

from .errors import DestinationNotEmpty, ExportError, InputError
from .atomic import feed
from .lerobot_v21 import LeRobotV21Writer
from .lerobot_v30 import LeRobotV30Writer
from .robomimic import RobomimicWriter, write_robomimic
from .video import LEROBOT_DEFAULT, VideoSettings

LEROBOT_VERSIONS = ("v3.0", "v2.1")


def lerobot_writer(out_dir: str | os.PathLike, dataset: Mapping, version: str = "v3.0"):
    """A streaming LeRobot writer of ``version`` ("v3.0" or "v2.1")."""
    if version == "v3.0":
        return LeRobotV30Writer(out_dir, dataset)
    if version == "v2.1":
        return LeRobotV21Writer(out_dir, dataset)
    raise InputError("version", f"must be one of {list(LEROBOT_VERSIONS)}, got {version!r}")


def write_lerobot(
    out_dir: str | os.PathLike, dataset: Mapping, episodes: Iterable[Mapping], version: str = "v3.0"
) -> Path:
    """Writes a LeRobot dataset of ``version`` to ``out_dir``; returns ``out_dir``."""
    return feed(lerobot_writer(out_dir, dataset, version), episodes)


__all__ = [
    "LEROBOT_DEFAULT",
    "LEROBOT_VERSIONS",
    "DestinationNotEmpty",
    "ExportError",
    "InputError",
    "LeRobotV21Writer",
    "LeRobotV30Writer",
    "RobomimicWriter",
    "VideoSettings",
    "lerobot_writer",
    "write_lerobot",
    "write_robomimic",
]
