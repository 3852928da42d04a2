"""LeRobotDataset v3.0 (what lerobot >= 0.4 reads), written from plain arrays.

Layout under the dataset root, as lerobot 0.4's own recorder leaves it::

    meta/info.json                                   codebase_version "v3.0", fps, features, totals, paths
    meta/stats.json                                  dataset statistics (with quantiles)
    meta/tasks.parquet                               task strings (the index) -> task_index
    meta/subtasks.parquet                            subtask strings -> subtask_index (if names are given)
    meta/episodes/chunk-000/file-000.parquet         one row per episode: length, tasks, where its frames
                                                     and video frames are, its statistics (stats/<key>/<stat>)
    data/chunk-000/file-000.parquet                  the frames of many episodes, one row group per episode
    videos/<key>/chunk-000/file-000.mp4              one camera's frames of many episodes, back to back

A data file takes episodes until it would pass 100 MB, a video file until 200 MB; then the file index goes
on (1000 files to a chunk folder). An episode's video frames start at ``from_timestamp`` in its file.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from . import parquet, stats
from .lerobot_common import CHUNKS_SIZE, LeRobotWriterBase, write_json
from .lerobot_input import CheckedEpisode
from .video import VideoWriter, video_info

CODEBASE_VERSION = "v3.0"
# LeRobot's size limits of one data, video and episode-metadata file, in MB (2**20 bytes).
DATA_FILE_SIZE_MB = 100
VIDEO_FILE_SIZE_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
MB = 1024 * 1024


def next_file(chunk_index: int, file_index: int) -> tuple[int, int]:
    """The (chunk, file) after this one: a chunk folder holds CHUNKS_SIZE files."""
    if file_index == CHUNKS_SIZE - 1:
        return chunk_index + 1, 0
    return chunk_index, file_index + 1


class _DataFile:
    """The open frame table file: chunk/file index, writer, frames written into it."""

    def __init__(self, root: Path, chunk_index: int, file_index: int, schema: pa.Schema) -> None:
        self.chunk_index, self.file_index = chunk_index, file_index
        self.path = root / DATA_PATH.format(chunk_index=chunk_index, file_index=file_index)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = pq.ParquetWriter(str(self.path), schema=schema, compression="snappy", use_dictionary=True)
        self.frames = 0


class _VideoFile:
    """The open video file of one camera."""

    def __init__(self, root: Path, key: str, chunk_index: int, file_index: int, shape: tuple, fps: int, settings):
        self.chunk_index, self.file_index = chunk_index, file_index
        path = root / VIDEO_PATH.format(video_key=key, chunk_index=chunk_index, file_index=file_index)
        self.writer = VideoWriter(path, width=shape[1], height=shape[0], fps=fps, settings=settings)


def _would_overflow(size_bytes: int, frames_in_file: int, new_frames: int, limit_mb: int) -> bool:
    """LeRobot's rule: start a new file when the current size plus the episode's estimate reaches the limit."""
    if frames_in_file == 0:
        return False
    per_frame = size_bytes / frames_in_file
    return size_bytes + per_frame * new_frames >= limit_mb * MB


class LeRobotV30Writer(LeRobotWriterBase):
    """Writes a LeRobotDataset v3.0 into ``out_dir``, one ``add_episode`` at a time, then ``finish``."""

    codebase_version = CODEBASE_VERSION
    with_quantiles = True

    def __init__(self, out_dir: str | os.PathLike, dataset: Mapping) -> None:
        super().__init__(out_dir, dataset)
        self._data: _DataFile | None = None
        self._videos: dict[str, _VideoFile] = {}
        self._first_video: dict[str, Path] = {}
        self.episode_rows: list[dict] = []

    def _store(self, episode_index: int, episode: CheckedEpisode, columns: dict[str, np.ndarray]) -> None:
        table = parquet.frame_table(columns, "datasets4")
        if self._data is None:
            self._data = _DataFile(self.root, 0, 0, table.schema)
        elif _would_overflow(self._data.path.stat().st_size, self._data.frames, episode.length, DATA_FILE_SIZE_MB):
            self._data.writer.close()
            chunk, file = next_file(self._data.chunk_index, self._data.file_index)
            self._data = _DataFile(self.root, chunk, file, table.schema)
        self._data.writer.write_table(table)
        self._data.frames += episode.length

        row: dict = {
            "episode_index": episode_index,
            "tasks": [episode.task],
            "length": episode.length,
            "data/chunk_index": self._data.chunk_index,
            "data/file_index": self._data.file_index,
            "dataset_from_index": self.total_frames,
            "dataset_to_index": self.total_frames + episode.length,
        }
        for key, frames in episode.images.items():
            current = self._videos.get(key)
            if current is None:
                current = _VideoFile(self.root, key, 0, 0, frames.shape[1:3], self.spec.fps, self.spec.video)
                self._first_video[key] = current.writer.path
            elif _would_overflow(current.writer.size_bytes(), current.writer.frames, episode.length, VIDEO_FILE_SIZE_MB):
                current.writer.close()
                chunk, file = next_file(current.chunk_index, current.file_index)
                current = _VideoFile(self.root, key, chunk, file, frames.shape[1:3], self.spec.fps, self.spec.video)
            self._videos[key] = current
            start = current.writer.frames
            current.writer.write(frames)
            row[f"videos/{key}/chunk_index"] = current.chunk_index
            row[f"videos/{key}/file_index"] = current.file_index
            row[f"videos/{key}/from_timestamp"] = start / self.spec.fps
            row[f"videos/{key}/to_timestamp"] = (start + episode.length) / self.spec.fps
        self.episode_rows.append(row)

    def _close_files(self) -> None:
        if self._data is not None:
            self._data.writer.close()
            self._data = None
        for current in self._videos.values():
            current.writer.close()
        self._videos = {}

    def _video_infos(self) -> dict[str, dict] | None:
        self._close_files()
        return {key: video_info(path) for key, path in self._first_video.items()}

    def _release(self) -> None:
        self._close_files()

    def _write_meta(self, info_features: dict[str, dict]) -> None:
        self._close_files()
        self._write_episodes()
        tasks = self.task_list()
        parquet.write_table(
            parquet.indexed_table(tasks, {"task_index": np.arange(len(tasks), dtype=np.int64)}),
            self._path("meta/tasks.parquet"),
        )
        if self.spec.subtasks is not None:
            names = list(self.spec.subtasks)
            parquet.write_table(
                parquet.indexed_table(names, {"subtask_index": np.arange(len(names), dtype=np.int64)}),
                self._path("meta/subtasks.parquet"),
            )
        write_json(stats.to_json(stats.aggregate(self.episode_stats)), self.root / "meta/stats.json")
        own = {"chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILE_SIZE_MB,
               "video_files_size_in_mb": VIDEO_FILE_SIZE_MB}
        write_json(self.info(info_features, own, DATA_PATH, VIDEO_PATH), self.root / "meta/info.json")

    def _path(self, relative: str) -> Path:
        path = self.root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def _write_episodes(self) -> None:
        """The episode rows with their statistics, split into files of at most DATA_FILE_SIZE_MB."""
        rows = []
        for row, ep_stats in zip(self.episode_rows, self.episode_stats, strict=True):
            full = dict(row)
            for key, values in ep_stats.items():
                for name, value in values.items():
                    full[f"stats/{key}/{name}"] = np.asarray(value).tolist()
            rows.append(full)
        table = pa.Table.from_pylist(rows)
        per_row = max(1, table.nbytes // max(1, table.num_rows))
        rows_per_file = max(1, (DATA_FILE_SIZE_MB * MB) // per_row)
        chunk, file = 0, 0
        for start in range(0, table.num_rows, rows_per_file):
            part = table.slice(start, rows_per_file)
            count = part.num_rows
            part = part.append_column("meta/episodes/chunk_index", pa.array([chunk] * count, type=pa.int64()))
            part = part.append_column("meta/episodes/file_index", pa.array([file] * count, type=pa.int64()))
            parquet.write_table(part, self._path(EPISODES_PATH.format(chunk_index=chunk, file_index=file)))
            chunk, file = next_file(chunk, file)

