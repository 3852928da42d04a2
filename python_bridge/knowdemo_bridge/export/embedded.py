"""The writers as Rust's ``knowdemo export`` drives them through the embedded bridge (``knowdemo_ffi::export``).

Rust opens a writer (``open_writer``), hands over one episode at a time as its non-array entries plus a flat
dict of numpy arrays keyed by their place in the episode dict (nested keys joined by ``/``, as in the
``.npz`` of ``files``), and calls the writer's ``finish`` or ``abort``.
"""

from __future__ import annotations

from collections.abc import Mapping

from . import RobomimicWriter, lerobot_writer
from .errors import InputError
from .files import nest


def open_writer(target: str, out: str, dataset: Mapping, version: str):
    """A streaming writer: ``target`` ``lerobot`` (``version`` v3.0 or v2.1) or ``robomimic``."""
    if target == "lerobot":
        return lerobot_writer(out, dataset, version)
    if target == "robomimic":
        return RobomimicWriter(out, dataset)
    raise InputError("target", f"must be 'lerobot' or 'robomimic', got {target!r}")


def add_episode(writer, scalars: Mapping, arrays: Mapping) -> None:
    """Gives ``writer`` one episode made of ``scalars`` and the ``arrays`` nested by their ``/`` paths."""
    episode = dict(scalars)
    for path, value in arrays.items():
        nest(episode, path.split("/"), value)
    writer.add_episode(episode)
