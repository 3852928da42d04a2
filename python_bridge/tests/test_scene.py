"""knowdemo_bridge.scene: the Drake plant of a scene as Rust sends it, its poses, the rest check and the
renderer."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
# This checkout's bridge, ahead of any other installed copy.
sys.path.insert(0, str(ROOT / "python_bridge"))

from bridge_data import bundled_scene, scene_request  # noqa: E402
from knowdemo_bridge import scene  # noqa: E402

TASKS = ["drawer_storage", "two_fruit_placement", "close_microwave", "cup_in_drawer", "cup_to_cabinet"]
ASSETS = ROOT / "models" / "assets"


def translation(x: float, y: float, z: float) -> list:
    return [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0]


def small_scene(cup_z: float = 0.0) -> dict:
    """A table and a cup (no parts), the cup's base at height cup_z, seen from the front at 160 x 120."""
    # the camera frame (Drake's: +x right, +y down, +z forward) looking along world +y from y = -0.6
    camera = {"name": "test", "width": 160, "height": 120, "fx": 110.0, "fy": 110.0, "cx": 80.0, "cy": 60.0}
    camera["world_from_camera"] = [1.0, 0.0, 0.0, 0.5, 0.0, 0.0, 1.0, -0.6, 0.0, -1.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0]

    def entity(id, asset, fixed, pose):
        return {"id": id, "urdf": str(ASSETS / asset), "fixed": fixed, "world_from_entity": pose, "joints": {}, "parts": []}

    return {
        "file": "small/scene.json",
        "entities": [
            entity("table", "table/table.urdf", True, translation(0.35, 0.0, 0.0)),
            entity("cup", "cup/cup.urdf", False, translation(0.5, 0.0, cup_z)),
        ],
        "camera": camera,
        "robot": None,
    }


def built(scene_data: dict, robot: bool = False) -> "scene.Built":
    r = scene_request(scene_data)
    return scene.build(
        scene_data,
        robot=robot,
        renderer=False,
        time_step=r["time_step"],
        contact_model=r["contact_model"],
        sap_near_rigid_threshold=r["sap_near_rigid_threshold"],
        plant=r["plant"],
    )


@pytest.mark.parametrize("task", TASKS)
def test_every_task_builds_with_every_entity(task):
    b = built(bundled_scene(task))
    assert set(b.instances) == {e.id for e in b.spec.entities}
    fixed = {e.id for e in b.spec.entities if e.fixed}
    # Free bodies get 7 positions (quaternion + position); welded furniture only its articulated joints.
    free = [e for e in b.spec.entities if not e.fixed]
    articulated = sum(len(e.joints) for e in b.spec.entities if e.fixed)
    assert b.plant.num_positions() == 7 * len(free) + articulated
    assert "table" in fixed


def test_part_frames_follow_the_drawer_joint():
    data = bundled_scene("drawer_storage")
    layout = scene.nominal_layout(scene.scene_spec(data))
    closed = scene.part_poses(scene_request(data, layout=layout))
    layout["joint_positions"]["cabinet"]["drawer_joint"] = 0.2
    opened = scene.part_poses(scene_request(data, layout=layout))
    a = np.array(closed["parts"]["cabinet/handle"]).reshape(4, 4)
    b = np.array(opened["parts"]["cabinet/handle"]).reshape(4, 4)
    # The cabinet faces the robot (yaw pi): the drawer opens towards -x in the world.
    assert np.allclose(b[:3, 3] - a[:3, 3], [-0.2, 0.0, 0.0], atol=1e-9)
    body = np.array(opened["parts"]["cabinet/body"]).reshape(4, 4)
    assert np.allclose(body, np.array(closed["parts"]["cabinet/body"]).reshape(4, 4))


def test_a_resting_cup_stays_and_a_dropped_cup_falls():
    rest = scene.check_rest(scene_request(small_scene(0.0), duration_s=0.5))
    assert rest["penetrations"] == []
    assert rest["max_displacement_m"]["cup"] < 1e-3
    drop = scene.check_rest(scene_request(small_scene(0.05), duration_s=0.5))
    assert drop["max_displacement_m"]["cup"] > 0.04


def test_a_sunken_cup_is_a_penetration():
    report = scene.check_rest(scene_request(small_scene(-0.01), duration_s=0.02))
    assert report["penetrations"], report
    assert {report["penetrations"][0]["a"].split("/")[0], report["penetrations"][0]["b"].split("/")[0]} == {"table", "cup"}


def test_render_writes_a_png_of_the_camera_size(tmp_path):
    out = tmp_path / "r.png"
    r = scene.render(scene_request(small_scene(), output=str(out)))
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
    b = built(bundled_scene("cup_in_drawer"), robot=True)
    X = b.plant.GetFrameByName("panda_link0", b.robot).CalcPoseInWorld(b.plant_context)
    assert np.allclose(X.GetAsMatrix4(), np.eye(4))
    q = b.plant.GetJointByName("panda_joint4", b.robot).get_angle(b.plant_context)
    assert math.isclose(q, -2.356194, abs_tol=1e-9)


def test_describe_reports_urdf_joints_and_free_bodies():
    d = scene.describe(scene_request(bundled_scene("close_microwave")))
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
