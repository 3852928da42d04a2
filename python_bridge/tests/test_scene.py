"""knowdemo_bridge.scene: the Drake plant of a scene file, its poses, the rest check and the renderer."""

from __future__ import annotations

import json
import math
from pathlib import Path

import sys

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
# This checkout's bridge, ahead of any other installed copy.
sys.path.insert(0, str(ROOT / "python_bridge"))

from knowdemo_bridge import scene  # noqa: E402
TASKS = ["drawer_storage", "two_fruit_placement", "close_microwave", "cup_in_drawer", "cup_to_cabinet"]
ASSETS = ROOT / "models" / "assets"


def small_scene(tmp_path: Path, cup_z: float = 0.0) -> Path:
    """A table and a cup (absolute asset paths), the cup's base at height cup_z."""
    doc = {
        "format": "knowdemo.scene/1",
        "task": "small",
        "camera": {
            "intrinsics": {"width": 160, "height": 120, "fx": 110.0, "fy": 110.0, "cx": 80.0, "cy": 60.0},
            "look_at": {"eye": [0.0, -0.6, 0.6], "target": [0.5, 0.0, 0.0]},
        },
        "entities": [
            {"id": "table", "asset": str(ASSETS / "table/table.urdf"), "fixed": True, "pose": {"xyz": [0.35, 0, 0]}},
            {"id": "cup", "asset": str(ASSETS / "cup/cup.urdf"), "pose": {"xyz": [0.5, 0.0, cup_z]}},
        ],
    }
    p = tmp_path / "scene.json"
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize("task", TASKS)
def test_every_task_builds_with_every_entity(task):
    path = ROOT / "models" / "tasks" / task / "scene.json"
    built = scene.build(path)
    assert set(built.instances) == {e.id for e in built.spec.entities}
    fixed = {e.id for e in built.spec.entities if e.fixed}
    # Free bodies get 7 positions (quaternion + position); welded furniture only its articulated joints.
    free = [e for e in built.spec.entities if not e.fixed]
    articulated = sum(len(e.joints) for e in built.spec.entities if e.fixed)
    assert built.plant.num_positions() == 7 * len(free) + articulated
    assert "table" in fixed


def test_part_frames_follow_the_drawer_joint():
    path = ROOT / "models" / "tasks" / "drawer_storage" / "scene.json"
    spec = scene.load_scene(path)
    layout = scene.nominal_layout(spec)
    closed = scene.part_poses({"scene": str(path), "layout": layout})
    layout["joint_positions"]["cabinet"]["drawer_joint"] = 0.2
    opened = scene.part_poses({"scene": str(path), "layout": layout})
    a = np.array(closed["parts"]["cabinet/handle"]).reshape(4, 4)
    b = np.array(opened["parts"]["cabinet/handle"]).reshape(4, 4)
    # The cabinet faces the robot (yaw pi): the drawer opens towards -x in the world.
    assert np.allclose(b[:3, 3] - a[:3, 3], [-0.2, 0.0, 0.0], atol=1e-9)
    body = np.array(opened["parts"]["cabinet/body"]).reshape(4, 4)
    assert np.allclose(body, np.array(closed["parts"]["cabinet/body"]).reshape(4, 4))


def test_look_at_matches_drake_camera_convention():
    X = scene.look_at([0, 0, 1], [1, 0, 1]).GetAsMatrix4()
    # +z forward along world +x, +x right = world -y, +y down = world -z
    assert np.allclose(X[:3, 2], [1, 0, 0]) and np.allclose(X[:3, 0], [0, -1, 0]) and np.allclose(X[:3, 1], [0, 0, -1])


def test_a_resting_cup_stays_and_a_dropped_cup_falls(tmp_path):
    rest = scene.check_rest({"scene": str(small_scene(tmp_path, 0.0)), "duration_s": 0.5})
    assert rest["penetrations"] == []
    assert rest["max_displacement_m"]["cup"] < 1e-3
    drop = scene.check_rest({"scene": str(small_scene(tmp_path, 0.05)), "duration_s": 0.5})
    assert drop["max_displacement_m"]["cup"] > 0.04


def test_a_sunken_cup_is_a_penetration(tmp_path):
    report = scene.check_rest({"scene": str(small_scene(tmp_path, -0.01)), "duration_s": 0.02})
    assert report["penetrations"], report
    assert {report["penetrations"][0]["a"].split("/")[0], report["penetrations"][0]["b"].split("/")[0]} == {"table", "cup"}


def test_render_writes_a_png_of_the_camera_size(tmp_path):
    out = tmp_path / "r.png"
    r = scene.render({"scene": str(small_scene(tmp_path)), "output": str(out)})
    assert (r["width"], r["height"]) == (160, 120)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    try:
        from PIL import Image
    except ImportError:
        return
    img = np.asarray(Image.open(out))
    assert img.shape == (120, 160, 3)
    assert img.std() > 5  # not a blank image


def test_png_writer_round_trips(tmp_path):
    rgb = (np.arange(4 * 5 * 3) % 256).astype(np.uint8).reshape(4, 5, 3)
    p = tmp_path / "x.png"
    scene.write_png(p, rgb)
    try:
        from PIL import Image
    except ImportError:
        pytest.skip("no PIL to read the PNG back")
    assert np.array_equal(np.asarray(Image.open(p)), rgb)


def test_robot_is_added_when_prepared():
    if not scene.robot_available():
        pytest.skip("the prepared Panda is missing (scripts/setup)")
    path = ROOT / "models" / "tasks" / "cup_in_drawer" / "scene.json"
    built = scene.build(path, robot=True)
    X = built.plant.GetFrameByName("panda_link0", built.robot).CalcPoseInWorld(built.plant_context)
    assert np.allclose(X.GetAsMatrix4(), np.eye(4))
    q = built.plant.GetJointByName("panda_joint4", built.robot).get_angle(built.plant_context)
    assert math.isclose(q, -2.356194, abs_tol=1e-9)


def test_describe_reports_urdf_joints_and_free_bodies():
    path = ROOT / "models" / "tasks" / "close_microwave" / "scene.json"
    d = scene.describe({"scene": str(path)})
    door = d["joints"]["microwave/door_joint"]
    assert door["type"] == "revolute" and (door["lower"], door["upper"]) == (0.0, 1.9)
    assert door["axis"] == [0.0, 0.0, 1.0] and (door["parent"], door["child"]) == ("body", "door")
    assert d["bodies"]["microwave/body"]["free"] is False
    assert d["bodies"]["can_1/can"] == {"mass_kg": 0.25, "free": True}


def test_committed_assets_are_what_the_generator_writes():
    import importlib.util

    spec = importlib.util.spec_from_file_location("gen_assets", ROOT / "scripts" / "gen_assets.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert gen.main(["--check"]) == 0, "models/assets differs from scripts/gen-assets: rerun it and commit"
