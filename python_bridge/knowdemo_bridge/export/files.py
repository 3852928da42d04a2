"""The writers' input as a file pair: a JSON description plus an ``.npz`` of the arrays.

The JSON file is ``{"dataset": {...}, "episodes": [{"key": KEY, ...}, ...]}``: the dataset description as
the writer takes it, and per episode its non-array entries (``task``, ``split``) with a ``key``. Every
array of episode ``KEY`` is the ``.npz`` member ``KEY/<path>``, where ``<path>`` is the array's place in
the episode dict, nested keys joined by ``/`` (``ep0/observation.state``, ``ep0/obs/agentview_image``,
``ep0/datagen_info/object_poses/cup``). Members are read one episode at a time, so a dataset larger than
memory streams through. ``write_files`` makes such a pair from episode dicts (tests, benchmarks).
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

from .errors import InputError


def _flatten(prefix: str, value: Mapping, out: dict[str, np.ndarray], scalars: dict) -> None:
    for key, item in value.items():
        if isinstance(item, Mapping):
            sub: dict = {}
            _flatten(f"{prefix}/{key}", item, out, sub)
            if sub:
                scalars[key] = sub
        elif isinstance(item, (str, bool, int, float)) or item is None:
            scalars[key] = item
        else:
            out[f"{prefix}/{key}"] = np.asarray(item)


def write_files(json_path: str | os.PathLike, npz_path: str | os.PathLike, dataset: Mapping, episodes) -> None:
    """Writes ``dataset`` and ``episodes`` (dicts of arrays and strings) as a JSON + ``.npz`` pair."""
    arrays: dict[str, np.ndarray] = {}
    entries = []
    for i, episode in enumerate(episodes):
        key = f"episode_{i:06d}"
        scalars: dict = {"key": key}
        _flatten(key, episode, arrays, scalars)
        entries.append(scalars)
    np.savez(npz_path, **arrays)
    Path(json_path).write_text(json.dumps({"dataset": dataset, "episodes": entries}, indent=1))


def _nest(target: dict, path: list[str], value) -> None:
    for part in path[:-1]:
        target = target.setdefault(part, {})
    target[path[-1]] = value


def read_files(json_path: str | os.PathLike, npz_path: str | os.PathLike) -> tuple[dict, Iterator[dict]]:
    """The dataset description and an iterator of episode dicts, read lazily from the file pair."""
    try:
        doc = json.loads(Path(json_path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise InputError(str(json_path), f"cannot read the JSON description: {err}") from err
    if not isinstance(doc, dict) or not isinstance(doc.get("dataset"), dict) or not isinstance(doc.get("episodes"), list):
        raise InputError(str(json_path), 'must be {"dataset": {...}, "episodes": [...]}')
    entries = doc["episodes"]
    keys = []
    for i, entry in enumerate(entries):
        key = entry.get("key") if isinstance(entry, dict) else None
        if not isinstance(key, str) or not key or "/" in key:
            raise InputError(f"{json_path}: episodes[{i}].key", "must be a non-empty string without '/'")
        keys.append(key)
    if len(set(keys)) != len(keys):
        raise InputError(f"{json_path}: episodes", "keys are not unique")
    try:
        archive = np.load(npz_path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise InputError(str(npz_path), f"cannot read the arrays: {err}") from err
    members: dict[str, list[str]] = {key: [] for key in keys}
    for name in archive.files:
        head = name.split("/", 1)[0]
        if head not in members or "/" not in name:
            archive.close()
            raise InputError(f"{npz_path}: {name}", "belongs to no episode of the JSON description")
        members[head].append(name)

    def episodes() -> Iterator[dict]:
        try:
            for key, entry in zip(keys, entries, strict=True):
                episode = {k: v for k, v in entry.items() if k != "key"}
                for name in members[key]:
                    try:
                        value = archive[name]
                    except (OSError, ValueError, zipfile.BadZipFile) as err:
                        raise InputError(f"{npz_path}: {name}", f"cannot read: {err}") from err
                    _nest(episode, name.split("/")[1:], value)
                yield episode
        finally:
            archive.close()

    return doc["dataset"], episodes()
