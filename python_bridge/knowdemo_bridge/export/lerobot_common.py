"""What the LeRobot v3.0 and v2.1 writers share: episode intake, frame columns, tasks, stats, info.json.

``LeRobotWriterBase`` takes episodes one at a time (``add_episode``), checks them, numbers frames and
tasks, computes the episode's statistics, and hands the format-specific writer its frame columns; the
subclass stores them (``_store``) and finishes the folder (``_finish``). ``finish`` commits the staged
folder to its destination; ``abort`` (or any error) removes it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from . import stats as stats_mod
from .atomic import StagedDir
from .errors import InputError
from .lerobot_input import CheckedEpisode, LeRobotSpec, check_episode, features

# LeRobot's limit on files in one chunk folder.
CHUNKS_SIZE = 1000


def write_json(data: dict, path: Path) -> None:
    """JSON as LeRobot writes it (indent 4, UTF-8 kept)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=4, ensure_ascii=False)


class LeRobotWriterBase:
    """Shared intake of LeRobot episodes; subclasses define the on-disk layout."""

    codebase_version = ""
    with_quantiles = False

    def __init__(self, out_dir: str | os.PathLike, dataset: Mapping) -> None:
        self.spec = LeRobotSpec.from_json(dataset)
        self._stage = StagedDir(out_dir)
        self.root = self._stage.path
        self.tasks: dict[str, int] = {}
        self.episode_lengths: list[int] = []
        self.episode_tasks: list[str] = []
        self.episode_stats: list[dict[str, stats_mod.Stats]] = []
        self.total_frames = 0
        self._first: CheckedEpisode | None = None
        self._done = False

    # The per-format parts.
    def _store(self, episode_index: int, episode: CheckedEpisode, columns: dict[str, np.ndarray]) -> None:
        raise NotImplementedError

    def _finish(self, info_features: dict[str, dict]) -> None:
        raise NotImplementedError

    def _video_infos(self) -> dict[str, dict] | None:
        raise NotImplementedError

    def add_episode(self, episode: Mapping) -> int:
        """Checks and writes one episode (layout in the package docstring); returns its episode index."""
        if self._done:
            raise RuntimeError("the export is finished")
        index = len(self.episode_lengths)
        try:
            checked = check_episode(self.spec, episode, f"episodes[{index}]")
            if self._first is None:
                self._first = checked
            else:
                for key, frames in checked.images.items():
                    want = self._first.images[key].shape[1:]
                    if frames.shape[1:] != want:
                        raise InputError(f"episodes[{index}].{key}",
                                         f"frames are {list(frames.shape[1:])}, episode 0 has {list(want)}")
            task_index = self.tasks.setdefault(checked.task, len(self.tasks))
            length = checked.length
            frame_index = np.arange(length, dtype=np.int64)
            columns = dict(checked.columns)
            seconds = frame_index / self.spec.fps
            columns["timestamp"] = seconds.astype(np.float32)
            columns["frame_index"] = frame_index
            columns["episode_index"] = np.full(length, index, dtype=np.int64)
            columns["index"] = np.arange(self.total_frames, self.total_frames + length, dtype=np.int64)
            columns["task_index"] = np.full(length, task_index, dtype=np.int64)
            ep_stats: dict[str, stats_mod.Stats] = {}
            for key in features(self.spec, checked, None):
                if key in checked.images:
                    ep_stats[key] = stats_mod.image_stats(checked.images[key], self.with_quantiles)
                else:
                    # Timestamps are reduced in float64, as lerobot does before it stores them as float32.
                    values = seconds if key == "timestamp" else columns[key]
                    ep_stats[key] = stats_mod.vector_stats(values, self.with_quantiles)
            self._store(index, checked, columns)
        except BaseException:
            self.abort()
            raise
        self.episode_stats.append(ep_stats)
        self.episode_lengths.append(length)
        self.episode_tasks.append(checked.task)
        self.total_frames += length
        return index

    def finish(self) -> Path:
        """Writes the metadata and moves the folder to its destination; returns the destination."""
        if self._done:
            raise RuntimeError("the export is finished")
        try:
            if self._first is None:
                raise InputError("episodes", "no episode was given")
            self._finish(features(self.spec, self._first, self._video_infos()))
            self._done = True
            return self._stage.commit()
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        """Drops everything written so far; the destination stays as it was."""
        self._done = True
        self._stage.abort()

    def task_list(self) -> list[str]:
        return sorted(self.tasks, key=self.tasks.__getitem__)

    def base_info(self, info_features: dict[str, dict]) -> dict:
        """The ``info.json`` keys both formats have, in LeRobot's order."""
        return {
            "codebase_version": self.codebase_version,
            "robot_type": self.spec.robot_type,
            "total_episodes": len(self.episode_lengths),
            "total_frames": self.total_frames,
            "total_tasks": len(self.tasks),
        }

