"""What Rust sends the bridge, for the bridge's own tests: the resolved scenes of the bundled tasks, the
default settings and the robot constants, as tests/scene_index.rs writes them (``data/bridge/``, paths relative to the project;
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
#: Rust's Panda constants (``src/robot``): ``home`` and the joint limits (rad), ``fingers_open_m`` (a request
#: key of the planning world), ``gripper_max_width_m`` and ``effort_limits`` (request keys of the simulation).
ROBOT: dict = _SETTINGS["robot"]


def bundled_scene(task: str) -> dict:
    """The scene Rust sends for the bundled task ``task``, its paths made absolute."""
    scene = json.loads((DATA / f"{task}.json").read_text())
    scene["file"] = str(ROOT / scene["file"])
    for e in scene["entities"]:
        e["urdf"] = str(ROOT / e["urdf"])
    if scene.get("robot"):
        scene["robot"]["urdf"] = str(ROOT / scene["robot"]["urdf"])
    if scene["camera"].get("background"):
        scene["camera"]["background"]["path"] = str(ROOT / scene["camera"]["background"]["path"])
    return scene


def scene_request(scene: dict, **keys) -> dict:
    """A scene-call request: ``scene`` with the default settings and ``keys``."""
    return {**SCENE_SETTINGS, "scene": scene, "robot": False, **keys}


def simulate_request(scene: dict, **keys) -> dict:
    """A simulation request: ``scene`` with the default settings and ``keys`` (``trajectory`` at least)."""
    return {
        **SIMULATE_SETTINGS,
        "scene": scene,
        "rate_hz": 10.0,
        "render": False,
        "gripper_max_width_m": ROBOT["gripper_max_width_m"],
        "effort_limits": ROBOT["effort_limits"],
        **keys,
    }
