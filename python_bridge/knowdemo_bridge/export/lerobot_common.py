"""What the LeRobot v3.0 and v2.1 writers share: episode intake, frame columns, tasks, stats, info.json.

``LeRobotWriterBase`` takes episodes one at a time (``add_episode``), checks them, numbers frames and
tasks, computes the episode's statistics, and hands the format-specific writer its frame columns; the
subclass stores them (``_store``) and writes the metadata (``_write_meta``). ``finish`` commits the staged
folder to its destination; ``abort`` (or any error) removes it (``atomic.StagedWriter``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from . import stats as stats_mod
from .atomic import StagedDir, StagedWriter
from .errors import InputError
from .lerobot_input import CheckedEpisode, LeRobotSpec, check_episode, features

# LeRobot's limit on files in one chunk folder.
CHUNKS_SIZE = 1000


def write_json(data: dict, path: Path) -> None:
    """JSON as LeRobot writes it (indent 4, UTF-8 kept)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=4, ensure_ascii=False)


class LeRobotWriterBase(StagedWriter):
    """Shared intake of LeRobot episodes; subclasses define the on-disk layout."""

    codebase_version = ""
    with_quantiles = False

    def __init__(self, out_dir: str | os.PathLike, dataset: Mapping) -> None:
        self.spec = LeRobotSpec.from_json(dataset)
        super().__init__(StagedDir(out_dir))
        self.root = self._stage.path
        self.tasks: dict[str, int] = {}
        self.episode_lengths: list[int] = []
        self.episode_tasks: list[str] = []
        self.episode_stats: list[dict[str, stats_mod.Stats]] = []
        self.total_frames = 0
        self._first: CheckedEpisode | None = None

    # The per-format parts.
    def _store(self, episode_index: int, episode: CheckedEpisode, columns: dict[str, np.ndarray]) -> None:
        raise NotImplementedError

    def _write_meta(self, info_features: dict[str, dict]) -> None:
        raise NotImplementedError

    def _video_infos(self) -> dict[str, dict] | None:
        raise NotImplementedError

    def _write_episode(self, episode: Mapping) -> int:
        """Checks and writes one episode; returns its episode index."""
        index = len(self.episode_lengths)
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
        self.episode_stats.append(ep_stats)
        self.episode_lengths.append(length)
        self.episode_tasks.append(checked.task)
        self.total_frames += length
        return index

    def _complete(self) -> None:
        if self._first is None:
            raise InputError("episodes", "no episode was given")
        self._write_meta(features(self.spec, self._first, self._video_infos()))

    def task_list(self) -> list[str]:
        return sorted(self.tasks, key=self.tasks.__getitem__)

    def info(self, info_features: dict[str, dict], own: dict, data_path: str, video_path: str) -> dict:
        """``info.json`` in LeRobot's key order, with the format's ``own`` keys after the totals."""
        episodes = len(self.episode_lengths)
        return {
            "codebase_version": self.codebase_version,
            "robot_type": self.spec.robot_type,
            "total_episodes": episodes,
            "total_frames": self.total_frames,
            "total_tasks": len(self.tasks),
            **own,
            "fps": self.spec.fps,
            "splits": {"train": f"0:{episodes}"},
            "data_path": data_path,
            "video_path": video_path if self.spec.cameras else None,
            "features": info_features,
        }
