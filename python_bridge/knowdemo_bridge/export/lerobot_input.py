"""The LeRobot writers' input, checked: a dataset description and episodes of plain arrays.

The layout is documented in the package docstring (``knowdemo_bridge.export``). ``LeRobotSpec.from_json``
reads the description; ``check_episode`` checks one episode against it and returns its arrays in the dtypes
the dataset stores. Both raise ``InputError`` naming the key that is wrong.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from .errors import InputError
from .video import VideoSettings

STATE = "observation.state"
ENV_STATE = "observation.environment_state"
ACTION = "action"
IMAGE_PREFIX = "observation.images."
# Columns every LeRobot frame has, filled by the writer.
DEFAULT_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
# Stored dtype of a label column, by the dtype kind of the input array.
LABEL_DTYPES = {"b": "bool", "i": "int64", "u": "int64", "f": "float32"}


@dataclasses.dataclass(frozen=True)
class LeRobotSpec:
    """What every episode of a LeRobot export has: rate, robot, names, cameras, labels."""

    fps: int
    robot_type: str
    state_names: tuple[str, ...]
    action_names: tuple[str, ...]
    environment_state_names: tuple[str, ...]
    cameras: tuple[str, ...]
    labels: tuple[str, ...]
    subtasks: tuple[str, ...] | None
    video: VideoSettings

    @staticmethod
    def from_json(data: Mapping) -> LeRobotSpec:
        def names(key: str, required: bool = True) -> tuple[str, ...]:
            value = data.get(key)
            if value is None and not required:
                return ()
            if not isinstance(value, (list, tuple)) or not all(isinstance(n, str) and n for n in value):
                raise InputError(f"dataset.{key}", "must be a list of non-empty strings")
            if len(set(value)) != len(value):
                raise InputError(f"dataset.{key}", f"has duplicates: {list(value)}")
            return tuple(value)

        fps = data.get("fps")
        if not isinstance(fps, int) or isinstance(fps, bool) or fps <= 0:
            raise InputError("dataset.fps", f"must be a positive integer, got {fps!r}")
        robot_type = data.get("robot_type")
        if not isinstance(robot_type, str) or not robot_type:
            raise InputError("dataset.robot_type", f"must be a non-empty string, got {robot_type!r}")
        state_names = names("state_names")
        action_names = names("action_names")
        environment_state_names = names("environment_state_names", required=False)
        cameras = names("cameras", required=False)
        for camera in cameras:
            if "/" in camera or "." in camera:
                raise InputError("dataset.cameras", f"camera name {camera!r} must not contain '/' or '.'")
        labels = names("labels", required=False)
        for label in labels:
            if label.startswith(("observation.", "action")) or "/" in label or label in DEFAULT_COLUMNS:
                raise InputError(
                    "dataset.labels",
                    f"label {label!r} must not start with 'observation.' or 'action', contain '/', "
                    f"or be one of {list(DEFAULT_COLUMNS)}",
                )
        subtasks = names("subtasks", required=False) or None
        if subtasks is not None and "subtask_index" not in labels:
            raise InputError("dataset.subtasks", "given without a 'subtask_index' label")
        try:
            video = VideoSettings.from_json(data.get("video"))
        except (TypeError, ValueError) as err:
            raise InputError("dataset.video", str(err)) from err
        known = {"fps", "robot_type", "state_names", "action_names", "environment_state_names", "cameras", "labels",
                 "subtasks", "video"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError("dataset", f"unknown keys {unknown}; known: {sorted(known)}")
        return LeRobotSpec(fps, robot_type, state_names, action_names, environment_state_names, cameras, labels,
                           subtasks, video)

    def image_keys(self) -> list[str]:
        return [IMAGE_PREFIX + camera for camera in self.cameras]


@dataclasses.dataclass
class CheckedEpisode:
    """One episode's arrays in stored dtypes: float32 state/environment state/action, uint8 images, labels by LABEL_DTYPES."""

    task: str
    length: int
    columns: dict[str, np.ndarray]
    images: dict[str, np.ndarray]


def check_episode(spec: LeRobotSpec, episode: Mapping, where: str) -> CheckedEpisode:
    """Checks ``episode`` against ``spec``; ``where`` names it in errors (e.g. ``episodes[3]``)."""
    task = episode.get("task")
    if not isinstance(task, str) or not task:
        raise InputError(f"{where}.task", f"must be a non-empty string, got {task!r}")
    expected = {"task", STATE, ACTION, *spec.image_keys(), *spec.labels}
    if spec.environment_state_names:
        expected.add(ENV_STATE)
    missing = sorted(expected - set(episode))
    if missing:
        raise InputError(where, f"missing keys {missing}")
    unknown = sorted(set(episode) - expected)
    if unknown:
        raise InputError(where, f"unknown keys {unknown}; the dataset declares {sorted(expected)}")

    def array(key: str) -> np.ndarray:
        value = np.asarray(episode[key])
        if value.ndim == 0:
            raise InputError(f"{where}.{key}", "must have one row per frame")
        return value

    state = array(STATE)
    length = state.shape[0]
    if length < 1:
        raise InputError(f"{where}.{STATE}", "has no frames")

    def rows(key: str, value: np.ndarray) -> None:
        if value.shape[0] != length:
            raise InputError(f"{where}.{key}", f"has {value.shape[0]} frames, {STATE} has {length}")

    def vector(key: str, width: int) -> np.ndarray:
        value = array(key)
        rows(key, value)
        if value.shape != (length, width):
            raise InputError(f"{where}.{key}", f"must have shape [{length}, {width}], got {list(value.shape)}")
        if value.dtype.kind not in "fiu":
            raise InputError(f"{where}.{key}", f"must be numeric, got {value.dtype}")
        value = value.astype(np.float32)
        if not np.all(np.isfinite(value)):
            raise InputError(f"{where}.{key}", "has non-finite values")
        return value

    columns: dict[str, np.ndarray] = {
        STATE: vector(STATE, len(spec.state_names)),
        ACTION: vector(ACTION, len(spec.action_names)),
    }
    if spec.environment_state_names:
        columns[ENV_STATE] = vector(ENV_STATE, len(spec.environment_state_names))
    images: dict[str, np.ndarray] = {}
    for key in spec.image_keys():
        frames = array(key)
        rows(key, frames)
        if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[3] != 3:
            raise InputError(f"{where}.{key}", f"must be uint8 [T, H, W, 3], got {frames.dtype} {list(frames.shape)}")
        if frames.shape[1] % 2 or frames.shape[2] % 2:
            raise InputError(f"{where}.{key}", f"height and width must be even, got {list(frames.shape[1:3])}")
        images[key] = frames
    for key in spec.labels:
        value = array(key)
        rows(key, value)
        if value.shape != (length,):
            raise InputError(f"{where}.{key}", f"must have shape [{length}], got {list(value.shape)}")
        stored = LABEL_DTYPES.get(value.dtype.kind)
        if stored is None:
            raise InputError(f"{where}.{key}", f"must be bool, integer or float, got {value.dtype}")
        columns[key] = value.astype(stored)
    if spec.subtasks is not None:
        sub = columns["subtask_index"]
        if sub.min() < 0 or sub.max() >= len(spec.subtasks):
            raise InputError(f"{where}.subtask_index", f"must index dataset.subtasks (0..{len(spec.subtasks) - 1})")
    return CheckedEpisode(task, length, columns, images)


def features(spec: LeRobotSpec, first: CheckedEpisode, video_infos: dict[str, dict] | None) -> dict[str, dict]:
    """LeRobot's ``features`` of ``info.json``: ours in input order, then the default columns."""
    out: dict[str, dict] = {
        STATE: {"dtype": "float32", "shape": [len(spec.state_names)], "names": list(spec.state_names)},
        ACTION: {"dtype": "float32", "shape": [len(spec.action_names)], "names": list(spec.action_names)},
    }
    if spec.environment_state_names:
        names = list(spec.environment_state_names)
        out[ENV_STATE] = {"dtype": "float32", "shape": [len(names)], "names": names}
    for key, frames in first.images.items():
        entry = {"dtype": "video", "shape": [int(frames.shape[1]), int(frames.shape[2]), 3],
                 "names": ["height", "width", "channels"]}
        if video_infos is not None:
            entry["info"] = video_infos[key]
        out[key] = entry
    for key in spec.labels:
        out[key] = {"dtype": str(first.columns[key].dtype), "shape": [1], "names": None}
    out["timestamp"] = {"dtype": "float32", "shape": [1], "names": None}
    for key in ("frame_index", "episode_index", "index", "task_index"):
        out[key] = {"dtype": "int64", "shape": [1], "names": None}
    return out
