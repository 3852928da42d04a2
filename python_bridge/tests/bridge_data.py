"""What Rust sends the bridge, for the bridge's own tests: the resolved scenes of the bundled tasks and the
default settings, as tests/scene_index.rs writes them (``data/bridge/``, paths relative to the project;
regenerate with ``KNOWDEMO_UPDATE_GOLDEN=1 cargo test --test scene_index``)."""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parent / "data" / "bridge"

_SETTINGS = json.loads((DATA / "settings.json").read_text())
#: The request keys of Rust's default ``SceneCallSettings`` (poses, describe, rest check, render).
SCENE_SETTINGS: dict = _SETTINGS["scene"]
#: The request keys of Rust's default ``SimulationOptions``.
SIMULATE_SETTINGS: dict = _SETTINGS["simulate"]


def bundled_scene(task: str) -> dict:
    """The scene Rust sends for the bundled task ``task``, its paths made absolute."""
    scene = json.loads((DATA / f"{task}.json").read_text())
    scene["file"] = str(ROOT / scene["file"])
    for e in scene["entities"]:
        e["urdf"] = str(ROOT / e["urdf"])
    if scene.get("robot"):
        scene["robot"]["urdf"] = str(ROOT / scene["robot"]["urdf"])
    return scene


def scene_request(scene: dict, **keys) -> dict:
    """A scene-call request: ``scene`` with the default settings and ``keys``."""
    return {**SCENE_SETTINGS, "scene": scene, "robot": False, **keys}


def simulate_request(scene: dict, **keys) -> dict:
    """A simulation request: ``scene`` with the default settings and ``keys`` (``trajectory`` at least)."""
    return {**SIMULATE_SETTINGS, "scene": scene, "rate_hz": 10.0, "render": False, **keys}
