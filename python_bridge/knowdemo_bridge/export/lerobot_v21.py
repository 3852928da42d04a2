"""LeRobotDataset v2.1 (what lerobot 0.3 and openpi's pinned lerobot read), written from plain arrays.

Layout under the dataset root, as lerobot 0.3's own recorder leaves it::

    meta/info.json                                          codebase_version "v2.1", fps, features, totals
    meta/tasks.jsonl                                        {"task_index", "task"} per line
    meta/episodes.jsonl                                     {"episode_index", "tasks", "length"} per line
    meta/episodes_stats.jsonl                               {"episode_index", "stats"} per line (no quantiles)
    data/chunk-000/episode_000000.parquet                   one frame table per episode
    videos/chunk-000/<key>/episode_000000.mp4               one video per episode and camera

Episode e lives in chunk e // 1000. v2.1 has no ``meta/stats.json``: loaders aggregate the episodes' stats.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from . import parquet, stats
from .lerobot_common import CHUNKS_SIZE, LeRobotWriterBase, write_json
from .lerobot_input import CheckedEpisode
from .video import VideoWriter, video_info

CODEBASE_VERSION = "v2.1"
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"


def _append_jsonl(path: Path, item: dict) -> None:
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(item, ensure_ascii=False) + "\n")


class LeRobotV21Writer(LeRobotWriterBase):
    """Writes a LeRobotDataset v2.1 into ``out_dir``, one ``add_episode`` at a time, then ``finish``."""

    codebase_version = CODEBASE_VERSION
    with_quantiles = False

    def __init__(self, out_dir: str | os.PathLike, dataset: Mapping) -> None:
        super().__init__(out_dir, dataset)
        (self.root / "meta").mkdir()
        self._first_video: dict[str, Path] = {}

    def _store(self, episode_index: int, episode: CheckedEpisode, columns: dict[str, np.ndarray]) -> None:
        chunk = episode_index // CHUNKS_SIZE
        path = self.root / DATA_PATH.format(episode_chunk=chunk, episode_index=episode_index)
        path.parent.mkdir(parents=True, exist_ok=True)
        parquet.write_table(parquet.frame_table(columns, "datasets3"), path)
        for key, frames in episode.images.items():
            video_path = self.root / VIDEO_PATH.format(episode_chunk=chunk, video_key=key, episode_index=episode_index)
            writer = VideoWriter(video_path, width=frames.shape[2], height=frames.shape[1], fps=self.spec.fps,
                                 settings=self.spec.video)
            try:
                writer.write(frames)
            finally:
                writer.close()
            self._first_video.setdefault(key, video_path)

    def _video_infos(self) -> dict[str, dict] | None:
        return {key: video_info(path) for key, path in self._first_video.items()}

    def _write_meta(self, info_features: dict[str, dict]) -> None:
        meta = self.root / "meta"
        for task in self.task_list():
            _append_jsonl(meta / "tasks.jsonl", {"task_index": self.tasks[task], "task": task})
        for index, (length, task) in enumerate(zip(self.episode_lengths, self.episode_tasks, strict=True)):
            _append_jsonl(meta / "episodes.jsonl", {"episode_index": index, "tasks": [task], "length": length})
        for index, ep_stats in enumerate(self.episode_stats):
            _append_jsonl(meta / "episodes_stats.jsonl", {"episode_index": index, "stats": stats.to_json(ep_stats)})
        episodes = len(self.episode_lengths)
        own = {"total_videos": episodes * len(self.spec.cameras),
               "total_chunks": (episodes + CHUNKS_SIZE - 1) // CHUNKS_SIZE, "chunks_size": CHUNKS_SIZE}
        write_json(self.info(info_features, own, DATA_PATH, VIDEO_PATH), meta / "info.json")
