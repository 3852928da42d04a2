"""Closed-loop sessions (knowdemo_bridge.closed_loop) on the Cup-in-Drawer scene: a fixed action stream
drives the arm through the rollouts' controllers, and a real websocket server on 127.0.0.1 speaking
openpi's protocol (knowdemo_bridge.policy_wire) gets the documented observation; its failures end the
session with their reason. The end-to-end evaluation is tests/evaluate_cli.rs."""

import threading

import numpy as np
import pytest

from bridge_data import ROBOT, bundled_scene, simulate_request
from knowdemo_bridge import closed_loop, policy_wire, scene

SCENE = bundled_scene("cup_in_drawer")
HOME = np.array(ROBOT["home"], float)
#: the scene's movable entities, sorted (what evaluate passes as environment_objects)
MOVABLE = sorted(e["id"] for e in SCENE["entities"] if not e.get("fixed", False))
#: the scene's articulated joints at x0, <entity>/<joint> (what evaluate passes as environment_joints)
JOINTS = {f"{e['id']}/{j}": q for e in SCENE["entities"] for j, q in e["joints"].items()}

pytestmark = pytest.mark.skipif(not scene.robot_available(), reason="the prepared Panda is missing (scripts/setup)")


def x0_position(entity: str) -> np.ndarray:
    """The entity's position in the nominal layout (the scene's ``world_from_entity``), m."""
    (e,) = [e for e in SCENE["entities"] if e["id"] == entity]
    return np.asarray(e["world_from_entity"], float).reshape(4, 4)[:3, 3]


def request(policy, action="joint_position", **keys):
    base = simulate_request(SCENE, trajectory=None)
    base.pop("trajectory")
    return {
        **base,
        "q0": list(HOME),
        "width0": ROBOT["gripper_max_width_m"],
        "control_hz": 10.0,
        "action": action,
        "images": False,
        "prompt": "put the cup in the drawer",
        "environment_objects": MOVABLE,
        "environment_joints": sorted(JOINTS) + ["gone/joint"],
        "max_steps": 50,
        "policy": policy,
        **keys,
    }


def run(req, steps=100):
    """Runs a session to its end: the last reply and every frame's streams (key -> list)."""
    reply = closed_loop.start(req)
    sid = reply["session"]
    streams = {k: list(v) for k, v in reply["streams"].items() if isinstance(v, list)}
    try:
        while reply["end"] is None:
            reply = closed_loop.advance({"session": sid, "steps": steps})
            for k in streams:
                streams[k] += reply["streams"][k]
    finally:
        closed_loop.close({"session": sid})
    return reply, streams


def test_a_joint_stream_moves_the_arm_to_its_targets_and_ends_when_used_up():
    goal = HOME.copy()
    goal[0] += 0.3
    ramp = [list(HOME + (goal - HOME) * min(1.0, k / 10)) + [0.0] for k in range(1, 21)]
    start = closed_loop.start(request({"kind": "actions", "actions": ramp}))
    sid = start["session"]
    got = [start]
    while got[-1]["end"] is None:
        got.append(closed_loop.advance({"session": sid, "steps": 7}))
    closed_loop.close({"session": sid})
    end = got[-1]
    assert end["end"]["kind"] == "policy_end"
    assert end["steps"] == 20
    times = [t for r in got for t in r["streams"]["time_s"]]
    assert np.allclose(times, np.arange(21) * 0.1, atol=1e-9)  # 10 Hz frames, each once
    q = np.array([q for r in got for q in r["streams"]["q"]])
    assert abs(q[-1][0] - goal[0]) < 2e-3, q[-1]
    assert not any(c for r in got for c in r["streams"]["gripper_close"])


def test_closing_commands_start_the_force_grasp():
    actions = [list(HOME) + [1.0]] * 6
    reply, streams = run(request({"kind": "actions", "actions": actions}), steps=3)
    assert reply["end"]["kind"] == "policy_end"
    assert streams["grasping"][-1] and streams["gripper_close"][-1]
    assert max(streams["fingers_m"][-1]) < 0.01


def test_eef_delta_moves_the_tcp_by_the_increment():
    actions = [[0.0, 0.0, -0.01, 0.0, 0.0, 0.0, 0.0]] * 10
    start = closed_loop.start(request({"kind": "actions", "actions": actions}, action="eef_delta"))
    sid = start["session"]
    z0 = start["streams"]["world_from_tcp"][0][11]
    reply = start
    frames = []
    while reply["end"] is None:
        reply = closed_loop.advance({"session": sid, "steps": 20})
        frames += reply["streams"]["world_from_tcp"]
    reply = closed_loop.advance({"session": sid, "steps": 5, "hold": True})
    frames += reply["streams"]["world_from_tcp"]
    closed_loop.close({"session": sid})
    assert abs((frames[-1][11] - z0) - (-0.10)) < 0.005, frames[-1][11] - z0


class Server:
    """openpi's websocket policy server, as its WebsocketPolicyServer behaves: metadata on connect, then a
    packed reply per packed observation. ``reply(obs, n)`` makes the n-th reply (None: close)."""

    def __init__(self, reply):
        from websockets.sync.server import serve

        self.seen = []
        self.reply = reply

        def handler(ws):
            ws.send(policy_wire.packb({"server": "test"}))
            n = 0
            for message in ws:
                obs = policy_wire.unpackb(message)
                self.seen.append(obs)
                out = self.reply(obs, n)
                n += 1
                if out is None:
                    ws.close()
                    return
                ws.send(out if isinstance(out, str) else policy_wire.packb(out))

        self.server = serve(handler, "127.0.0.1", 0, compression=None, max_size=None)
        self.port = self.server.socket.getsockname()[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def policy(self):
        return {"kind": "websocket", "uri": f"ws://127.0.0.1:{self.port}", "open_timeout_s": 5.0, "reply_timeout_s": 5.0}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.server.shutdown()


def hold_chunk(obs, n):
    return {"actions": np.tile(np.append(obs["observation/state"][:7], 0.0), (4, 1)).astype(np.float32)}


def test_the_server_gets_the_documented_observation_and_its_chunks_are_applied():
    cam = dict(SCENE["camera"], width=32, height=24, fx=30.0, fy=30.0, cx=16.0, cy=12.0)
    with Server(hold_chunk) as server:
        reply, _ = run(request(server.policy(), images=True, camera=cam, max_steps=10))
    assert reply["end"]["kind"] == "max_steps"
    assert len(server.seen) == 3  # chunks of 4: steps 0, 4, 8
    obs = server.seen[0]
    assert sorted(obs) == ["observation/environment_state", "observation/image", "observation/state", "prompt"]
    env = obs["observation/environment_state"]
    assert JOINTS, "the scene has articulated joints"
    assert env.dtype == np.float32 and env.shape == (7 * len(MOVABLE) + len(JOINTS) + 1,)
    # then the joints in the order asked: at x0 where the layout puts them, 0 for one the scene lacks
    assert np.allclose(env[7 * len(MOVABLE):], [JOINTS[j] for j in sorted(JOINTS)] + [0.0], atol=1e-4)
    # the cup's pose at x0: its nominal position, a unit quaternion with w >= 0
    cup = env[:7 * len(MOVABLE)].reshape(-1, 7)[MOVABLE.index("cup")]
    assert np.allclose(cup[:3], x0_position("cup"), atol=1e-4), cup
    assert abs(np.linalg.norm(cup[3:]) - 1) < 1e-5 and cup[6] >= 0
    assert obs["observation/state"].dtype == np.float32 and obs["observation/state"].shape == (8,)
    assert np.allclose(obs["observation/state"][:7], HOME, atol=1e-6)
    assert abs(obs["observation/state"][7] - ROBOT["gripper_max_width_m"]) < 1e-6
    assert obs["observation/image"].dtype == np.uint8 and obs["observation/image"].shape == (24, 32, 3)
    assert obs["observation/image"].std() > 0
    assert obs["prompt"] == "put the cup in the drawer"


@pytest.mark.parametrize(
    "reply, key",
    [
        (lambda obs, n: {"actions": np.zeros((2, 5))}, "policy:bad_action:shape"),
        (lambda obs, n: {"actions": np.full((2, 8), np.nan)}, "policy:bad_action:non_finite"),
        (lambda obs, n: {"action": np.zeros(8)}, "policy:bad_reply"),
        (lambda obs, n: "Traceback ...\nRuntimeError: boom", "policy:server_error"),
        (lambda obs, n: hold_chunk(obs, n) if n == 0 else None, "policy:disconnected"),
    ],
)
def test_a_bad_server_ends_the_session_with_its_reason(reply, key):
    with Server(reply) as server:
        end, streams = run(request(server.policy(), max_steps=20))
    assert end["end"]["kind"] == key, end["end"]
    assert len(streams["time_s"]) >= 1


def test_an_unreachable_server_ends_the_session_at_x0():
    with Server(hold_chunk) as server:
        policy = server.policy()
    end, streams = run(request(policy))
    assert end["end"]["kind"] == "policy:unreachable", end["end"]
    assert len(streams["time_s"]) == 1 and end["steps"] == 0


#: a wrist camera as Rust sends it (`wrist_camera_json`): 5 cm behind the TCP on its +x side, looking
#: along the approach axis
WRIST = {"name": "wrist", "width": 24, "height": 24, "fx": 14.0, "fy": 14.0, "cx": 12.0, "cy": 12.0,
         "tcp_from_camera": [0, 1, 0, 0.05, -1, 0, 0, 0, 0, 0, 1, -0.05, 0, 0, 0, 1]}


def test_the_wrist_camera_is_in_the_observation_and_the_recording_at_the_tcp_pose():
    from pydrake.math import RigidTransform

    cam = dict(SCENE["camera"], width=32, height=24, fx=30.0, fy=30.0, cx=16.0, cy=12.0)
    with Server(hold_chunk) as server:
        reply, streams = run(request(server.policy(), images=True, camera=cam, wrist_camera=WRIST, max_steps=4))
    obs = server.seen[0]
    assert sorted(obs) == ["observation/environment_state", "observation/image", "observation/state",
                           "observation/wrist_image", "prompt"]
    wrist = obs["observation/wrist_image"]
    assert wrist.dtype == np.uint8 and wrist.shape == (24, 24, 3) and wrist.std() > 0
    assert (reply["wrist_image_width"], reply["wrist_image_height"]) == (24, 24)
    assert len(streams["wrist_images"]) == len(streams["images"]) == len(streams["time_s"])
    # the camera's pose: the TCP's times the mount, and no background photo behind a moving view
    X_WT = RigidTransform(np.asarray(streams["world_from_tcp"][0]).reshape(4, 4))
    at = closed_loop.sim_mod.wrist_camera_at(WRIST, X_WT)
    assert "background" not in at
    expected = X_WT.GetAsMatrix4() @ np.asarray(WRIST["tcp_from_camera"], float).reshape(4, 4)
    assert np.allclose(np.asarray(at["world_from_camera"]).reshape(4, 4), expected)
    # the first recorded wrist frame is the observation's view (the same state, the same camera)
    import base64

    first = np.frombuffer(base64.b64decode(streams["wrist_images"][0]), np.uint8).reshape(24, 24, 3)
    assert np.array_equal(first, wrist)


def test_without_a_wrist_camera_nothing_of_it_is_observed_or_recorded():
    cam = dict(SCENE["camera"], width=16, height=12, fx=15.0, fy=15.0, cx=8.0, cy=6.0)
    with Server(hold_chunk) as server:
        reply, streams = run(request(server.policy(), images=True, camera=cam, max_steps=4))
    assert "observation/wrist_image" not in server.seen[0]
    assert streams["wrist_images"] == [] and reply["wrist_image_width"] == 0
