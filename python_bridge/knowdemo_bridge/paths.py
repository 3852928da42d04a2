"""Where things live: the project root, the venv's example-robot-data, the prepared models."""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: The project checkout (this file is python_bridge/knowdemo_bridge/paths.py).
PROJECT_ROOT = Path(__file__).resolve().parents[2]


def prepared_dir() -> Path:
    """The git-ignored folder the set-up writes prepared models to (``KNOWDEMO_MODELS`` overrides)."""
    override = os.environ.get("KNOWDEMO_MODELS")
    if override:
        return Path(override)
    return PROJECT_ROOT / "models" / "prepared"


def panda_dir() -> Path:
    """The prepared Panda: ``panda.urdf``, ``meshes/``, ``disabled_pairs.json``, ``manifest.json``."""
    return prepared_dir() / "panda"


def panda_urdf() -> Path:
    """The Drake- and Pinocchio-ready Panda URDF (absolute mesh paths, actuators)."""
    return panda_dir() / "panda.urdf"


def cmeel_share() -> Path:
    """``<venv>/lib/python3.X/site-packages/cmeel.prefix/share`` (example-robot-data's data root)."""
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "share"
        if (candidate / "example-robot-data").is_dir():
            return candidate
    raise FileNotFoundError(
        "example-robot-data is not installed in this Python's site-packages; run scripts/setup"
    )


def erd_panda_dir() -> Path:
    """The source Panda description shipped by the example-robot-data package."""
    return cmeel_share() / "example-robot-data" / "robots" / "panda_description"


class ModelMissing(FileNotFoundError):
    """A prepared model file is missing; the message says how to fix it."""


def require(path: Path, what: str) -> Path:
    """Returns ``path`` if it exists, else raises :class:`ModelMissing` naming it and the fix."""
    if not path.exists():
        raise ModelMissing(f"{what} is missing: {path} (fix: run scripts/setup to prepare the models)")
    return path
