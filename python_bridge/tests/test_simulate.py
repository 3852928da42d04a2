"""The contact simulation call on short synthetic trajectories (the full plan is simulated by the Rust
integration test tests/validate_sim.rs)."""

import base64
import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from bridge_data import ROBOT, SIMULATE_SETTINGS, bundled_scene, simulate_request
from knowdemo_bridge import scene, simulate


SCENE = bundled_scene("cup_in_drawer")
DATA = Path(__file__).resolve().parent / "data"
HOME = ROBOT["home"]


def hold(duration=0.3, close_from=None, q=HOME):
    times = list(np.arange(0.0, duration + 1e-9, 0.01))
    return {
        "time_s": times,
        "q": [list(q)] * len(times),
        "qd": [[0.0] * 7] * len(times),
        "gripper_width_m": [ROBOT["gripper_max_width_m"]] * len(times),
        "gripper_close": [close_from is not None and t >= close_from for t in times],
    }


pytestmark = pytest.mark.skipif(not scene.robot_available(), reason="the prepared Panda is missing (scripts/setup)")


def test_holding_home_records_frames_and_leaves_the_scene_at_rest():
    out = simulate.simulate(simulate_request(SCENE, trajectory=hold(0.3), settle_s=0.2, rate_hz=10))
    assert out["status"] == "ok", out["reason"]
    assert len(out["time_s"]) == 6  # 0.0 .. 0.5 s at 10 Hz
    q = np.array(out["q"])
    assert np.abs(q - np.array(HOME)).max() < 0.01  # PD holds the arm
    cup = np.array(out["entities"]["cup"]).reshape(-1, 4, 4)
    assert np.linalg.norm(cup[-1][:3, 3] - cup[0][:3, 3]) < 0.002
    assert "cabinet/drawer_joint" in out["joints"]
    assert np.allclose(out["fingers_m"][-1], [ROBOT["fingers_open_m"]] * 2, atol=1e-3)


def test_close_squeezes_the_fingers_shut_with_nothing_between():
    out = simulate.simulate(simulate_request(SCENE, trajectory=hold(0.4, close_from=0.0), settle_s=0.2))
    assert out["status"] == "ok", out["reason"]
    assert out["grasping"][-1]
    assert max(out["fingers_m"][-1]) < 0.005


def test_a_non_finite_command_is_a_divergence_status_not_an_exception():
    traj = hold(0.2)
    traj["q"] = [[float("nan")] * 7] * len(traj["time_s"])
    out = simulate.simulate(simulate_request(SCENE, trajectory=traj, settle_s=0.0))
    assert out["status"] == "diverged"
    assert out["reason"]


def test_images_cross_as_base64_rgb8_of_the_camera_size():
    cam = dict(SCENE["camera"])
    cam.update(width=32, height=24, fx=30.0, fy=30.0, cx=16.0, cy=12.0)
    out = simulate.simulate(simulate_request(SCENE, trajectory=hold(0.1), settle_s=0.0, render=True, camera=cam))
    assert out["status"] == "ok", out["reason"]
    assert (out["image_width"], out["image_height"]) == (32, 24)
    assert len(out["images"]) == len(out["time_s"])
    img = np.frombuffer(base64.b64decode(out["images"][0]), dtype=np.uint8)
    assert img.size == 32 * 24 * 3
    assert img.std() > 0  # not a blank image


def test_the_wrist_camera_renders_each_frame_from_that_frames_tcp_pose():
    # A camera on the hand looking along the approach axis; the arm moves joint 1, so the TCP and the view
    # move. Each wrist image must be the render of the camera dict at that frame's TCP pose.
    wrist = {"name": "wrist", "width": 24, "height": 24, "fx": 14.0, "fy": 14.0, "cx": 12.0, "cy": 12.0,
             "tcp_from_camera": [0, 1, 0, 0.05, -1, 0, 0, 0, 0, 0, 1, -0.05, 0, 0, 0, 1]}
    cam = dict(SCENE["camera"], width=16, height=12, fx=15.0, fy=15.0, cx=8.0, cy=6.0)
    traj = hold(0.3)
    traj["q"] = [[HOME[0] + 2.0 * t, *HOME[1:]] for t in traj["time_s"]]
    request = simulate_request(SCENE, trajectory=traj, settle_s=0.0, render=True, camera=cam, wrist_camera=wrist)
    out = simulate.simulate(request)
    assert out["status"] == "ok", out["reason"]
    assert (out["wrist_image_width"], out["wrist_image_height"]) == (24, 24)
    assert len(out["wrist_images"]) == len(out["images"]) == len(out["time_s"])
    images = [np.frombuffer(base64.b64decode(i), np.uint8).reshape(24, 24, 3) for i in out["wrist_images"]]
    assert not np.array_equal(images[0], images[-1]), "the view moves with the hand"

    # the same plant at the last frame's arm and fingers (nothing else moved), rendered from the camera
    # dict at the recorded TCP pose
    sim = simulate._Sim(request)
    try:
        simulate.set_x0(sim, request, out["q"][-1], float(sum(out["fingers_m"][-1])))
        X_WT = sim.tcp.CalcPoseInWorld(sim.built.plant_context)
        assert np.allclose(X_WT.GetAsMatrix4().reshape(-1), out["world_from_tcp"][-1], atol=1e-6)
        camera = simulate.wrist_camera_at(wrist, X_WT)
        assert "background" not in camera
        # the optical centre is the mount's offset in the TCP frame, the optical axis the TCP's z axis
        X_WC = np.asarray(camera["world_from_camera"]).reshape(4, 4)
        R_WT, p_WT = X_WT.rotation().matrix(), X_WT.translation()
        assert np.allclose(X_WC[:3, 3], p_WT + R_WT @ [0.05, 0.0, -0.05], atol=1e-9)
        assert np.allclose(X_WC[:3, 2], R_WT[:, 2], atol=1e-9)
        again = scene.render_rgb(sim.built, camera, sim.clip_m)
    finally:
        scene.release(sim.built)
    assert np.abs(again.astype(int) - images[-1].astype(int)).mean() < 2.0


def test_shut_fingers_close_fully_their_pads_filtered_against_each_other():
    out = simulate.simulate(simulate_request(SCENE, trajectory=hold(0.4, close_from=0.0), settle_s=0.2))
    assert out["status"] == "ok", out["reason"]
    # unfiltered, the two pads (1 mm proud each) met and held each finger 1 mm open
    assert max(out["fingers_m"][-1]) < 5e-4
    sim = simulate._Sim(simulate_request(SCENE, trajectory=hold(0.1)))
    inspector = sim.built.scene_graph.model_inspector()
    pads = [
        g
        for f in ("panda_leftfinger", "panda_rightfinger")
        for g in sim.built.plant.GetCollisionGeometriesForBody(sim.built.plant.GetBodyByName(f, sim.built.robot))
        if inspector.GetName(g).split("::")[-1].startswith("pad_")
    ]
    pad = SIMULATE_SETTINGS["finger_pads"]
    assert len(pads) == 2 * pad["columns"] * pad["rows"]
    stiffness = inspector.GetProximityProperties(pads[0]).GetProperty("material", "point_contact_stiffness")
    assert stiffness == pad["stiffness_n_m"]


def test_without_pads_the_fingers_keep_only_their_boxes():
    sim = simulate._Sim(simulate_request(SCENE, trajectory=hold(0.1), finger_pads=None))
    inspector = sim.built.scene_graph.model_inspector()
    finger = sim.built.plant.GetBodyByName("panda_leftfinger", sim.built.robot)
    names = [inspector.GetName(g) for g in sim.built.plant.GetCollisionGeometriesForBody(finger)]
    assert not [n for n in names if "pad_" in n]


def _push_request(name: str) -> dict:
    # Two Close-Microwave pushes recorded from `knowdemo generate models/tasks/close_microwave --seed 7`
    # (attempts 3 and 5); the recording named its scene file, which is the bundled scene Rust sends now.
    with gzip.open(DATA / name, "rt") as f:
        request = json.load(f)
    del request["scene"]
    return simulate_request(bundled_scene("close_microwave"), **request)


def test_a_rollout_does_not_depend_on_the_rollouts_before_it():
    # With one plant kept across calls, push b after push a ended with the door at 0.08 rad (0.0 alone).
    a, b = _push_request("microwave_push_a.json.gz"), _push_request("microwave_push_b.json.gz")
    simulate.simulate(a)
    after = simulate.simulate(b)
    alone = simulate.simulate(b)
    assert after["status"] == alone["status"] == "ok"
    assert np.array_equal(np.array(after["q"]), np.array(alone["q"]))
    assert after["joints"]["microwave/door_joint"] == alone["joints"]["microwave/door_joint"]
    assert after["joints"]["microwave/door_joint"][-1] < 0.02  # the push closed the door


def _reference_contacts(sim, results, acc):
    # The plain per-contact aggregation (labels by GeometryId, key ordered per contact), kept here as the
    # reference for the lean `simulate._contacts`.
    deepest = 0.0
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        pp = info.point_pair()
        f = float(abs(np.dot(info.contact_force(), pp.nhat_BA_W)))
        deepest = max(deepest, float(pp.depth))
        a, b = sim.geometry_label.get(pp.id_A), sim.geometry_label.get(pp.id_B)
        if a is not None and b is not None:
            simulate._add(acc, a, b, f)
    return deepest


def test_every_control_steps_contacts_are_aggregated_per_frame_as_the_plain_loop_would(monkeypatch):
    # A Close-Microwave push: the hand presses the door. Each control step's contacts go through both the
    # rollout's aggregation and the reference; the frames' contacts must be exactly the reference's.
    request = _push_request("microwave_push_a.json.gz")
    lean = simulate._contacts
    frames, current = [], {}
    record = simulate._record

    def both(sim, results, acc):
        deepest = _reference_contacts(sim, results, current)
        assert lean(sim, results, acc) == deepest
        return deepest

    def record_frame(sim, out, t, acc, camera, wrist=None):
        frames.append(sorted(current.items()))
        current.clear()
        record(sim, out, t, acc, camera, wrist)

    monkeypatch.setattr(simulate, "_contacts", both)
    monkeypatch.setattr(simulate, "_record", record_frame)
    out = simulate.simulate(request)
    assert out["status"] == "ok", out["reason"]
    got = [[((c["a"], c["b"]), c["max_normal_force_n"]) for c in frame] for frame in out["contacts"]]
    assert got == frames
    robot_door = {k for frame in frames for k, _ in frame if k[0].startswith("robot/") and k[1].startswith("microwave/")}
    assert robot_door  # the push touched the door: the check saw contacts


def _interp(times: np.ndarray, values: np.ndarray, t: float) -> np.ndarray:
    """One instant's linear interpolation of the samples, as the rollout loop did it step by step."""
    if t <= times[0]:
        return values[0]
    if t >= times[-1]:
        return values[-1]
    k = int(np.searchsorted(times, t, side="right")) - 1
    k = min(max(k, 0), len(times) - 2)
    a = (t - times[k]) / max(times[k + 1] - times[k], 1e-12)
    return (1 - a) * values[k] + a * values[k + 1]


def test_the_desired_arm_state_is_the_step_by_step_interpolation_bit_for_bit():
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.005, 0.02, 200)) - 0.005
    qs, qds = rng.normal(size=(200, 7)), rng.normal(size=(200, 7))
    ts = simulate._control_times(float(times[-1]) + 0.3, 0.004)
    q, qd, sample = simulate._desired_arm(times, qs, qds, ts)
    for i, t in enumerate(ts):
        tt = min(t, times[-1])
        assert np.array_equal(q[i], _interp(times, qs, tt))
        expect_qd = _interp(times, qds, tt) if t < times[-1] else np.zeros(7)
        assert np.array_equal(qd[i], expect_qd)
        k = max(min(int(np.searchsorted(times, tt, side="right")) - 1, len(times) - 1), 0)
        assert sample[i] == k
    # a single sample (at t = 0) holds it at rest
    q1, qd1, s1 = simulate._desired_arm(np.zeros(1), qs[:1], qds[:1], [0.0, 0.004])
    assert np.array_equal(q1, np.repeat(qs[:1], 2, axis=0)) and not qd1.any() and s1 == [0, 0]


def test_dumped_requests_replay_to_the_same_rollout(tmp_path, monkeypatch):
    monkeypatch.setenv("KNOWDEMO_DUMP_ROLLOUTS", str(tmp_path))
    request = simulate_request(SCENE, trajectory=hold(0.2, close_from=0.1), settle_s=0.1)
    first = simulate.simulate(request)
    (dump,) = tmp_path.glob("rollout_*.json")
    monkeypatch.delenv("KNOWDEMO_DUMP_ROLLOUTS")
    again = simulate.simulate(json.loads(dump.read_text()))
    assert first["q"] == again["q"] and first["contacts"] == again["contacts"]


def test_a_drake_failure_keeps_its_whole_message():
    from knowdemo_bridge.simulate import drake_message

    e = RuntimeError("SAP solver failed to converge.\nIterations: 100\nTry a smaller time step.")
    assert drake_message(e) == "drake: SAP solver failed to converge.\nIterations: 100\nTry a smaller time step."
    assert drake_message(RuntimeError()) == "drake: RuntimeError"
