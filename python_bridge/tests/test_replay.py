"""knowdemo_bridge.replay: the static Meshcat page of an episode follows its recorded streams, the scene's
articulated joints included."""

from __future__ import annotations

import base64
import math
import re
import sys
from pathlib import Path

import msgpack
import pytest

ROOT = Path(__file__).resolve().parents[2]
# This checkout's bridge, ahead of any other installed copy.
sys.path.insert(0, str(ROOT / "python_bridge"))

from bridge_data import ROBOT, SCENE_SETTINGS, bundled_scene  # noqa: E402
from knowdemo_bridge import replay, scene  # noqa: E402

pytestmark = pytest.mark.skipif(not scene.robot_available(), reason="the prepared Panda is missing (scripts/setup)")


def request(door: list[float]) -> dict:
    """A replay request of Close Microwave with the arm at home and the door at ``door`` per frame."""
    n = len(door)
    frames = {
        "time_s": [0.1 * k for k in range(n)],
        "q": [list(ROBOT["home"])] * n,
        "gripper_width_m": [0.08] * n,
        "objects": {},
        "joints": {"microwave/door_joint": door},
    }
    return {**SCENE_SETTINGS, "scene": bundled_scene("close_microwave"), "layout": None, "frames": frames,
            "camera": None}


def animation(html: str) -> dict:
    """The keyframes of the page's recording: per Meshcat path, per track (``.position``, ``.quaternion``)
    the values per frame. Meshcat's static page carries each command as msgpack in a base64 data URL."""
    for m in re.finditer(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        data = base64.b64decode(m.group(1))
        if b"set_animation" in data[:64]:
            command = msgpack.unpackb(data, raw=False)
            return {a["path"]: {t["name"]: [k["value"] for k in t["keys"]] for t in a["clip"]["tracks"]}
                    for a in command["animations"]}
    raise AssertionError("the page has no animation")


def door_angles(page: dict) -> list[float]:
    """The door's rotation about z per frame, from its quaternion (x, y, z, w) relative to frame 0."""
    quaternions = animation(page["html"])["/drake/visualizer/microwave/microwave/door"][".quaternion"]
    angles = [2.0 * math.atan2(q[2], q[3]) for q in quaternions]
    return [math.remainder(a - angles[0], 2.0 * math.pi) for a in angles]


def test_the_page_follows_the_recorded_door():
    still = replay.static_html(request([1.2, 1.2, 1.2, 1.2]))
    swung = replay.static_html(request([1.2, 0.8, 0.4, 0.0]))
    assert still["frames"] == swung["frames"] == 4
    assert door_angles(still) == pytest.approx([0.0] * 4, abs=1e-9)
    # The door turns by the recorded joint's change (about its vertical hinge: the sign is the asset's).
    turned = [abs(a) for a in door_angles(swung)]
    assert turned == pytest.approx([0.0, 0.4, 0.8, 1.2], abs=1e-6)


def test_the_page_aims_at_the_camera_target():
    page = replay.static_html({**request([1.2]), "camera": {"eye": [2.0, 0.5, 1.2], "target": [0.5, -0.25, 0.4]}})
    # Meshcat is y-up: the world's (x, y, z) is (x, z, -y) in the viewer.
    assert "viewer.set_camera_target([0.5, 0.4, 0.25]);" in page["html"]
    assert page["html"].rstrip().endswith("</html>")
    assert "set_camera_target([" not in replay.static_html(request([1.2]))["html"]


def test_recorded_joints_map_onto_the_plant():
    built = scene.built_from({**SCENE_SETTINGS, "scene": bundled_scene("close_microwave"), "layout": None,
                              "robot": False})
    try:
        joints = replay.scene_joints(built, ["microwave/door_joint", "microwave/no_such_joint", "gone/door_joint"])
        assert list(joints) == ["microwave/door_joint"]
        assert joints["microwave/door_joint"].name() == "door_joint"
    finally:
        scene.release(built)


def test_a_joint_stream_of_the_wrong_length_is_refused():
    bad = request([1.2, 1.2, 1.2])
    bad["frames"]["joints"]["microwave/door_joint"] = [1.2, 1.2]
    with pytest.raises(ValueError, match="3 frame times but 2 positions of joint 'microwave/door_joint'"):
        replay.static_html(bad)
