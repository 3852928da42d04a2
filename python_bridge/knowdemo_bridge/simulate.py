"""Contact simulation of one timed plan in Drake (the paper's "Simulation Validation", Drake for Isaac Sim).

The scene is :func:`knowdemo_bridge.scene.build` of the request's ``scene`` (Rust's resolved scene) with the
Panda (discrete SAP plant). The Panda is driven as a real Franka is: joint-space PD through the plant's
built-in PD controllers (implicit in SAP; gains ``arm_kp``/``arm_kd``, ``finger_kp``/``finger_kd``) with
gravity compensated (gravity disabled on the robot's model instance), tracking the trajectory's q/qd samples
(linearly interpolated at the control period ``control_dt``). The gripper follows its command: a width puts
both fingers at ``width / 2``, moving at ``finger_speed_m_s``; ``close`` starts a force grasp that squeezes
with a bounded force (``grasp_force_n`` per finger, the desired position kept ``F / kp`` inside the
measured one, so the PD pushes with ``F`` whatever the object's width). As on a Franka, the grasp lasts
through later width commands narrower than the fingers' opening (the planner's "hold at grasp width") and
ends with one wider by more than ``grasp_release_margin_m`` (release); each frame records whether the grasp
is on (``grasping``). Articulated joints of the assets are free with damping (``joint_damping`` unless the
asset sets more); objects are dynamic. ``finger_pads`` (or null) are the compliant fingertip pads
(:func:`add_finger_pads`). Each call starts from ``x0``: the request's layout, the robot at the
trajectory's first configuration.

Recorded at ``rate_hz``: time, arm q and qd, finger positions, ``world_from_tcp``, every entity's root pose
and articulated joint positions, and the contacts since the previous frame aggregated per pair of
geometries labelled ``model/body/geometry`` (``robot/...`` for the Panda; max normal force), optionally RGB
images from a camera (base64 rgb8) and from the wrist camera on the hand (``wrist_images``). After the trajectory the arm holds its last configuration for
``settle_s``.

A diverging simulation (NaN, a speed above ``max_speed``, a point penetration deeper than
``max_penetration_m``, a Drake exception) is ``status: "diverged"`` with its ``reason``; the frames recorded
so far are returned.

Every setting is a request key from Rust's ``SimulationOptions`` (this module has no values of its own):
``time_step``, ``control_dt``, ``settle_s``, ``grasp_force_n``, ``contact_model``,
``sap_near_rigid_threshold``, ``max_speed``, ``max_penetration_m``, ``grasp_release_margin_m``,
``finger_speed_m_s``, ``joint_damping``, the gains, ``finger_pads`` and ``plant`` (see
:mod:`knowdemo_bridge.scene`); besides them ``scene``, ``layout``, ``trajectory``, ``rate_hz``, ``render``,
``camera`` (optional: the scene's camera), ``wrist_camera`` (optional: a camera fixed to the TCP frame,
the intrinsics of a camera and ``tcp_from_camera``, row-major 4x4; each frame renders it from that frame's
TCP pose, see :func:`wrist_camera_at`), and from Rust's robot constants ``gripper_max_width_m`` (the
gripper's largest opening: width commands are clamped to it) and ``effort_limits`` (``arm``: N m per arm
joint, ``finger``: N, for actuators this module adds when the URDF's transmissions give none).

JSON call: :func:`simulate` (``knowdemo_ffi::json::call``, module ``simulate``). With the environment variable
``KNOWDEMO_DUMP_ROLLOUTS=DIR`` every request is also written to ``DIR/rollout_<pid>_<n>.json`` (to replay it:
``scripts/bench-rollout``).
"""

from __future__ import annotations

import base64
import itertools
import json
import os
import time

import numpy as np

from . import scene as scene_mod
from .robot import TCP_FRAME


def drake_message(e: BaseException) -> str:
    """A Drake failure as a divergence reason: ``drake: `` and Drake's whole message (a SAP convergence
    failure explains itself over several lines), or the exception's type when it has no message."""
    text = str(e).strip()
    return f"drake: {text if text else type(e).__name__}"


def _configure(request: dict):
    """What the simulation sets on the plant before it is finalised: no gravity on the robot, the finger
    pads, the PD gains, the assets' joint damping (all from the request)."""
    joint_damping = float(request["joint_damping"])
    pads = request["finger_pads"]
    arm_effort, finger_effort = request["effort_limits"]["arm"], float(request["effort_limits"]["finger"])

    def configure(plant, scene_graph, robot, instances):
        from pydrake.multibody.tree import PdControllerGains

        plant.set_gravity_enabled(robot, False)
        if pads is not None:
            add_finger_pads(plant, scene_graph, robot, pads)
        kp, kd = request["arm_kp"], request["arm_kd"]
        for i, name in enumerate(scene_mod.ARM_JOINTS):
            actuator = _actuator_of(plant, robot, name, float(arm_effort[i]))
            actuator.set_controller_gains(PdControllerGains(p=float(kp[i]), d=float(kd[i])))
        finger = PdControllerGains(p=float(request["finger_kp"]), d=float(request["finger_kd"]))
        for name in scene_mod.FINGER_JOINTS:
            _actuator_of(plant, robot, name, finger_effort).set_controller_gains(finger)
        for inst in instances.values():
            for j in plant.GetJointIndices(inst):
                joint = plant.get_joint(j)
                if joint.num_velocities() == 1 and joint.type_name() in ("prismatic", "revolute"):
                    if joint.default_damping() < joint_damping:
                        joint.set_default_damping(joint_damping)

    return configure


def add_finger_pads(plant, scene_graph, robot, pads: dict) -> int:
    """:func:`add_finger_pad` on both fingers, the pads filtered against the hand and both fingers (shut
    fingers would otherwise press their pads into each other). Returns how many spheres were added."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    hand = [plant.GetBodyByName(n, robot) for n in ("panda_hand", "panda_leftfinger", "panda_rightfinger")]
    before = {int(g.get_value()) for b in hand for g in plant.GetCollisionGeometriesForBody(b)}
    added = sum(add_finger_pad(plant, scene_graph, b, pads) for b in hand[1:])
    geoms = [g for b in hand for g in plant.GetCollisionGeometriesForBody(b)]
    pads = [g for g in geoms if int(g.get_value()) not in before]
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(GeometrySet(pads)).ExcludeBetween(GeometrySet(pads), GeometrySet(geoms))
    )
    return added


def add_finger_pad(plant, scene_graph, finger, pads: dict) -> int:
    """Registers the compliant pad spheres on the inner face of the finger's fingertip box: its collision
    box farthest along the finger (z), the face nearest the hand's centre plane (y = 0 of the finger frame,
    where the closed fingers meet). ``pads`` is Rust's ``FingerPads``: ``columns`` (across the finger) x
    ``rows`` (along it) spheres of ``sphere_radius_m``, protruding ``protrusion_m`` beyond the box, inset
    ``inset_m`` from the face's edges, each a point contact of ``stiffness_n_m`` and Coulomb ``friction``.
    Returns how many spheres were added (0 when the finger has no box)."""
    from pydrake.geometry import Box, ProximityProperties, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import CoulombFriction

    inspector = scene_graph.model_inspector()
    boxes = []
    for gid in plant.GetCollisionGeometriesForBody(finger):
        shape = inspector.GetShape(gid)
        if isinstance(shape, Box):
            boxes.append((float(inspector.GetPoseInFrame(gid).translation()[2]), gid, shape))
    if not boxes:
        return 0
    _, gid, box = max(boxes, key=lambda b: b[0])
    center = inspector.GetPoseInFrame(gid).translation()
    inward = -1.0 if center[1] > 0 else 1.0  # towards the other finger
    face_y = center[1] + inward * box.depth() / 2
    radius, inset = float(pads["sphere_radius_m"]), float(pads["inset_m"])
    friction, stiffness = float(pads["friction"]), float(pads["stiffness_n_m"])
    y = face_y - inward * (radius - float(pads["protrusion_m"]))
    cols, rows = int(pads["columns"]), int(pads["rows"])
    xs = np.linspace(center[0] - box.width() / 2 + inset, center[0] + box.width() / 2 - inset, cols)
    zs = np.linspace(center[2] - box.height() / 2 + inset, center[2] + box.height() / 2 - inset, rows)
    added = 0
    for i, x in enumerate(xs):
        for k, z in enumerate(zs):
            props = ProximityProperties()
            props.AddProperty("material", "coulomb_friction", CoulombFriction(friction, friction))
            props.AddProperty("material", "point_contact_stiffness", stiffness)
            plant.RegisterCollisionGeometry(finger, RigidTransform([float(x), float(y), float(z)]), Sphere(radius), f"pad_{i}{k}", props)
            added += 1
    return added


def _actuator_of(plant, robot, joint_name: str, effort_limit: float):
    """The joint's actuator; when the URDF's transmissions were not parsed as actuators, a new one with
    ``effort_limit`` (N m or N)."""
    joint = plant.GetJointByName(joint_name, robot)
    if plant.HasJointActuatorNamed(f"{joint_name}_motor", robot):
        return plant.GetJointActuatorByName(f"{joint_name}_motor", robot)
    for a in plant.GetJointActuatorIndices(robot):
        act = plant.get_joint_actuator(a)
        if act.joint().index() == joint.index():
            return act
    return plant.AddJointActuator(f"{joint_name}_motor", joint, effort_limit)


class _Sim:
    """The plant of one rollout (scene, present entities, renderer and step of the request)."""

    def __init__(self, request: dict):
        time_step = float(request["time_step"])
        self.built = scene_mod.build(
            request["scene"],
            request.get("layout"),
            robot=True,
            renderer=bool(request["render"]),
            time_step=time_step,
            contact_model=request["contact_model"],
            sap_near_rigid_threshold=request["sap_near_rigid_threshold"],
            plant=request["plant"],
            before_finalize=_configure(request),
        )
        b = self.built
        plant = b.plant
        self.time_step = time_step
        self.clip_m = scene_mod.clip_range(request["plant"])
        self.arm = [plant.GetJointByName(n, b.robot) for n in scene_mod.ARM_JOINTS]
        self.fingers = [plant.GetJointByName(n, b.robot) for n in scene_mod.FINGER_JOINTS]
        # desired-state layout of the robot instance's actuated joints (actuator order)
        self.actuated = [int(plant.get_joint_actuator(a).joint().index()) for a in plant.GetJointActuatorIndices(b.robot)]
        self.tcp = plant.GetFrameByName(TCP_FRAME, b.robot)
        self.entity_joints = []
        for eid, inst in sorted(b.instances.items()):
            for j in plant.GetJointIndices(inst):
                joint = plant.get_joint(j)
                if joint.num_positions() == 1 and joint.type_name() in ("prismatic", "revolute"):
                    self.entity_joints.append((f"{eid}/{joint.name()}", joint))
        self.body_label = {}
        robot_name = plant.GetModelInstanceName(b.robot)
        for bi in range(plant.num_bodies()):
            body = plant.get_body(_body_index(bi))
            model = plant.GetModelInstanceName(body.model_instance())
            if model == robot_name:
                label = f"robot/{body.name()}"
            elif model == "WorldModelInstance":
                label = f"world/{body.name()}"
            else:
                label = f"{model.split('::')[0]}/{body.name()}"
            self.body_label[int(bi)] = label
        self.geometry_label = {}
        inspector = b.scene_graph.model_inspector()
        for gid in inspector.GetAllGeometryIds():
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            if body is not None:
                name = inspector.GetName(gid).split("::")[-1]
                self.geometry_label[gid] = f"{self.body_label[int(body.index())]}/{name}"
        #: ``GeometryId.get_value()`` -> label, and (id A value, id B value) -> the pair's key (None when
        #: either is unlabelled), filled as contacts appear (:func:`_contacts`).
        self.label_of_value = {int(gid.get_value()): label for gid, label in self.geometry_label.items()}
        self.pair_key = {}

    def ordered_pair(self, id_a: int, id_b: int):
        a, b = self.label_of_value.get(id_a), self.label_of_value.get(id_b)
        return None if a is None or b is None else _ordered(a, b)


class ForceGripper:
    """The simulated Franka Hand's controller, shared by the planned rollout and the closed loop: a width
    command puts both fingers at ``width / 2`` (clamped to ``gripper_max_width_m``), moving at
    ``finger_speed_m_s``; ``close`` starts a force grasp that squeezes with ``grasp_force_n`` per finger (the
    desired position kept ``F / finger_kp`` inside the measured one). The grasp lasts through later width
    commands narrower than the fingers' opening (the object is in the way) and ends with one wider by more
    than ``grasp_release_margin_m`` (release). ``grasping`` says whether the grasp is on."""

    def __init__(self, request: dict, sim, width0: float):
        plant, robot = sim.built.plant, sim.built.robot
        actuated = [int(plant.get_joint_actuator(a).joint().index()) for a in plant.GetJointActuatorIndices(robot)]
        self.n_act = len(actuated)
        self.slots = [actuated.index(int(j.index())) for j in sim.fingers]
        self.q_index = [int(j.position_start()) for j in sim.fingers]
        self.force_offset = float(request["grasp_force_n"]) / float(request["finger_kp"])
        self.control_dt = float(request["control_dt"])
        self.max_step = float(request["finger_speed_m_s"]) * self.control_dt
        self.release_margin = float(request["grasp_release_margin_m"])
        self.max_width = float(request["gripper_max_width_m"])
        self.grasping = False
        self.cmd = [width0 / 2, width0 / 2]

    def command(self, xd: np.ndarray, qpos, width: float, close: bool) -> None:
        """Writes the fingers' desired state into ``xd`` (the robot's desired-state vector, actuator order)
        for a width command ``width`` (m) or ``close``, the plant's positions being ``qpos``."""
        n_act = self.n_act
        now = [float(qpos[p]) for p in self.q_index]
        measured = now[0] + now[1]
        target = min(max(width, 0.0), self.max_width)
        if close:
            self.grasping = True
        elif self.grasping and target > measured + self.release_margin:
            self.grasping = False
        for f, s in enumerate(self.slots):
            if self.grasping:
                xd[s], xd[n_act + s] = now[f] - self.force_offset, 0.0
                self.cmd[f] = now[f]
            else:
                # position moves at the gripper's speed (a Franka opens at up to 0.1 m/s in width)
                step = float(min(max(target / 2 - self.cmd[f], -self.max_step), self.max_step))
                self.cmd[f] += step
                xd[s], xd[n_act + s] = self.cmd[f], step / self.control_dt


def _body_index(i: int):
    from pydrake.multibody.tree import BodyIndex

    return BodyIndex(i)


def _sim_for(request: dict) -> _Sim:
    """A newly built plant for every rollout (0.2-0.4 s, a few per cent of a rollout). A plant kept across
    rollouts, even with a fresh copy of its initial context each time, made a rollout depend on which ones
    ran before it in the same process (a Close-Microwave push ended with the door at 0.08 rad after one
    earlier rollout and at 0.0 alone): results then changed with ``--jobs``."""
    return _Sim(request)


def _control_times(end: float, control_dt: float) -> list:
    """The rollout's control instants: 0, then ``control_dt`` on (accumulated, as the loop steps) up to
    ``end``."""
    ts = [0.0]
    t = 0.0
    while t < end - 1e-9:
        t = min(t + control_dt, end)
        ts.append(t)
    return ts


def _desired_arm(times: np.ndarray, qs: np.ndarray, qds: np.ndarray, control_ts: list):
    """Per control instant: the arm's desired q (the samples interpolated linearly at the instant, held
    before the first and after the last), qd (likewise, zero after the last sample) and the index of the
    trajectory sample in force (for the gripper command); vectorised, with the per-element arithmetic of
    interpolating one instant at a time."""
    t = np.asarray(control_ts, float)
    tt = np.minimum(t, times[-1])
    n = len(times)
    if n == 1:
        q = np.repeat(qs[:1], len(t), axis=0)
        qd = np.repeat(qds[:1], len(t), axis=0)
    else:
        k = np.clip(np.searchsorted(times, tt, side="right") - 1, 0, n - 2)
        a = ((tt - times[k]) / np.maximum(times[k + 1] - times[k], 1e-12))[:, None]
        q = (1 - a) * qs[k] + a * qs[k + 1]
        qd = (1 - a) * qds[k] + a * qds[k + 1]
        for values, out in ((qs, q), (qds, qd)):
            out[tt >= times[-1]] = values[-1]
            out[tt <= times[0]] = values[0]
    qd[t >= times[-1]] = 0.0
    sample = np.clip(np.searchsorted(times, tt, side="right") - 1, 0, n - 1)
    return q, qd, [int(k) for k in sample]


def _contacts(sim: _Sim, results, acc: dict) -> float:
    """Adds this step's contacts to ``acc`` ((a, b) -> max normal force); returns the deepest point penetration.

    Called after every control step, so it is kept lean: each pair's ordered key is made once per rollout
    (``sim.pair_key``, keyed by the ids' integer values: a dict keyed by ``GeometryId`` compares ids through
    pybind, ~4 us a lookup). What remains, ~18 us a contact, is the pybind accessors."""
    deepest = 0.0
    pair_key = sim.pair_key
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        pp = info.point_pair()
        f = float(abs(np.dot(info.contact_force(), pp.nhat_BA_W)))
        depth = float(pp.depth)
        if depth > deepest:
            deepest = depth
        ids = (pp.id_A.get_value(), pp.id_B.get_value())
        key = pair_key.get(ids, False)
        if key is False:
            key = pair_key[ids] = sim.ordered_pair(*ids)
        if key is not None:
            acc[key] = max(acc.get(key, 0.0), f)
    labels = sim.geometry_label
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        a = labels.get(surface.id_M())
        b = labels.get(surface.id_N())
        if a is None or b is None:
            continue
        F = info.F_Ac_W().translational()
        n = surface.face_normal(0) if surface.num_faces() > 0 else F
        nn = np.linalg.norm(n)
        f = float(abs(np.dot(F, n / nn))) if nn > 0 else float(np.linalg.norm(F))
        _add(acc, a, b, f)
    return deepest


def _divergence(sim: _Sim, x: np.ndarray, t: float, acc: dict, max_speed: float, max_penetration: float, contact_port):
    """Why the state ``x`` at ``t`` means the simulation diverged (non-finite, too fast, too deep a point
    penetration), or None; adds the step's contacts to ``acc`` when the state is finite and slow enough."""
    if not np.isfinite(x).all():
        return f"non-finite state at t = {t:.3f} s"
    nq = sim.built.plant.num_positions()
    vmax = float(np.abs(x[nq:]).max()) if len(x) > nq else 0.0
    if vmax > max_speed:
        return f"speed {vmax:.1f} exceeds {max_speed} at t = {t:.3f} s"
    deepest = _contacts(sim, contact_port.Eval(sim.built.plant_context), acc)
    if deepest > max_penetration:
        return f"penetration {deepest * 1000:.1f} mm at t = {t:.3f} s"
    return None


def _ordered(a: str, b: str) -> tuple:
    """The contact pair's key: the robot's geometry first, else the two labels in order."""
    if a.split("/")[0] != "robot" and (b.split("/")[0] == "robot" or b < a):
        a, b = b, a
    return (a, b)


def _add(acc: dict, a: str, b: str, f: float) -> None:
    key = _ordered(a, b)
    acc[key] = max(acc.get(key, 0.0), f)


def _matrix_list(X) -> list:
    return [float(x) for x in X.GetAsMatrix4().reshape(-1)]


def wrist_camera_at(wrist: dict, world_from_tcp) -> dict:
    """The camera dict of ``render_rgb`` for the wrist camera ``wrist`` (intrinsics and ``tcp_from_camera``)
    at the TCP pose ``world_from_tcp`` (a RigidTransform): ``world_from_camera = world_from_tcp @
    tcp_from_camera``. It has no ``background``: the view moves with the hand."""
    tcp_from_camera = np.asarray(wrist["tcp_from_camera"], float).reshape(4, 4)
    world_from_camera = world_from_tcp.GetAsMatrix4() @ tcp_from_camera
    camera = {k: wrist[k] for k in ("width", "height", "fx", "fy", "cx", "cy")}
    camera["world_from_camera"] = [float(x) for x in world_from_camera.reshape(-1)]
    return camera


def _record(sim: _Sim, out: dict, t: float, acc: dict, camera: dict | None, wrist: dict | None = None) -> None:
    """Appends the state at ``t`` to ``out`` (and an image from ``camera`` and one from the wrist camera
    ``wrist`` at this TCP pose, clipped at ``sim.clip_m``)."""
    b = sim.built
    plant, ctx = b.plant, b.plant_context
    out["time_s"].append(float(t))
    out["q"].append([float(j.get_angle(ctx)) for j in sim.arm])
    out["qd"].append([float(j.get_angular_rate(ctx)) for j in sim.arm])
    out["fingers_m"].append([float(j.get_translation(ctx)) for j in sim.fingers])
    world_from_tcp = sim.tcp.CalcPoseInWorld(ctx)
    out["world_from_tcp"].append(_matrix_list(world_from_tcp))
    for eid, root in sorted(b.roots.items()):
        out["entities"].setdefault(eid, []).append(_matrix_list(plant.EvalBodyPoseInWorld(ctx, root)))
    for name, joint in sim.entity_joints:
        out["joints"].setdefault(name, []).append(float(joint.GetOnePosition(ctx)))
    out["contacts"].append([{"a": a, "b": b_, "max_normal_force_n": f} for (a, b_), f in sorted(acc.items())])
    if camera is not None:
        rgb = scene_mod.render_rgb(b, camera, sim.clip_m)
        out["images"].append(base64.b64encode(np.ascontiguousarray(rgb, dtype=np.uint8).tobytes()).decode("ascii"))
    if wrist is not None:
        rgb = scene_mod.render_rgb(b, wrist_camera_at(wrist, world_from_tcp), sim.clip_m)
        out["wrist_images"].append(base64.b64encode(np.ascontiguousarray(rgb, dtype=np.uint8).tobytes()).decode("ascii"))


def set_x0(sim: _Sim, request: dict, q0, width0: float) -> None:
    """Puts the newly built plant's context at x0: the request's layout (the nominal one without), the arm
    at ``q0``, the fingers at ``width0 / 2`` each."""
    b = sim.built
    scene_mod.set_layout(b, request.get("layout") or scene_mod.nominal_layout(b.spec))
    for j, q in zip(sim.arm, q0):
        j.set_angle(b.plant_context, float(q))
    for j in sim.fingers:
        j.set_translation(b.plant_context, width0 / 2)


def request_camera(sim: _Sim, request: dict):
    """The camera to render from when the request renders (its own, else the scene's), else None."""
    if not request["render"]:
        return None
    return request.get("camera") or sim.built.spec.camera


def request_wrist_camera(request: dict):
    """The wrist camera to render from when the request renders and has one, else None."""
    if not request["render"]:
        return None
    return request.get("wrist_camera")


def new_streams() -> dict:
    """The recorded streams of a rollout, empty (filled by :func:`_record`)."""
    out = {k: [] for k in ("time_s", "q", "qd", "fingers_m", "world_from_tcp", "contacts", "images", "wrist_images", "grasping")}
    out["entities"], out["joints"] = {}, {}
    return out


def simulate(request: dict) -> dict:
    """Simulates ``trajectory`` (``time_s``, ``q``, ``qd``, ``gripper_width_m``, ``gripper_close`` per sample)
    from the layout; see the module docstring for the reply."""
    wall0 = time.perf_counter()
    _check_trajectory(request["trajectory"])
    dump_dir = os.environ.get("KNOWDEMO_DUMP_ROLLOUTS")
    if dump_dir:
        _dump(request, dump_dir)
    sim = _sim_for(request)
    try:
        return _rollout(request, sim, wall0)
    finally:
        # The plant and its renderer are freed now, on this thread (see scene.release).
        built = sim.built
        sim.__dict__.clear()
        scene_mod.release(built)


_DUMPED = itertools.count()


def _dump(request: dict, directory: str) -> None:
    path = os.path.join(directory, f"rollout_{os.getpid()}_{next(_DUMPED)}.json")
    os.makedirs(directory, exist_ok=True)
    with open(path + ".tmp", "w") as f:
        json.dump(request, f, default=lambda x: x.tolist() if hasattr(x, "tolist") else str(x))  # numpy values
    os.replace(path + ".tmp", path)


def _check_trajectory(traj: dict) -> None:
    n = len(traj["time_s"])
    if n == 0 or not all(len(traj[k]) == n for k in ("q", "qd", "gripper_width_m", "gripper_close")):
        raise ValueError("trajectory: time_s, q, qd, gripper_width_m and gripper_close must be equally long and non-empty")


def _rollout(request: dict, sim: _Sim, wall0: float) -> dict:
    from pydrake.systems.analysis import Simulator

    traj = request["trajectory"]
    times = np.asarray(traj["time_s"], float)
    qs = np.asarray(traj["q"], float).reshape(-1, 7)
    qds = np.asarray(traj["qd"], float).reshape(-1, 7)
    widths = np.asarray(traj["gripper_width_m"], float)
    closes = [bool(c) for c in traj["gripper_close"]]
    rate = float(request["rate_hz"])
    settle = float(request["settle_s"])
    control_dt = float(request["control_dt"])
    max_speed = float(request["max_speed"])
    max_penetration = float(request["max_penetration_m"])
    b = sim.built
    plant = b.plant
    # x0: the newly built plant's context at the layout, the robot at the trajectory's start
    w0 = 0.0 if closes[0] else min(max(widths[0], 0.0), float(request["gripper_max_width_m"]))
    set_x0(sim, request, qs[0], w0)
    ctx = b.plant_context
    camera = request_camera(sim, request)
    wrist = request_wrist_camera(request)
    out = new_streams()
    port = plant.get_desired_state_input_port(b.robot)
    n_act = len(sim.actuated)
    arm_slot = [sim.actuated.index(int(j.index())) for j in sim.arm]
    xd = np.zeros(2 * n_act)

    gripper = ForceGripper(request, sim, w0)
    end = float(times[-1] - times[0]) + settle
    t0 = float(times[0])
    times = times - t0
    # The arm's desired q, qd and the trajectory sample of every control step, computed at once: the same
    # arithmetic per element as interpolating step by step (the results are bit for bit the same).
    control_ts = _control_times(end, control_dt)
    arm_q, arm_qd, sample = _desired_arm(times, qs, qds, control_ts)
    arm_vslot = [n_act + s for s in arm_slot]

    def set_desired(i: int, qpos) -> None:
        """The desired state at control step ``i`` (time ``control_ts[i]``), the fingers from ``qpos``."""
        xd[arm_slot] = arm_q[i]
        xd[arm_vslot] = arm_qd[i]
        k = sample[i]
        gripper.command(xd, qpos, widths[k], closes[k])
        port.FixValue(ctx, xd)

    simulator = Simulator(b.diagram, b.context)
    set_desired(0, plant.GetPositions(ctx))
    simulator.Initialize()
    x = plant.GetPositionsAndVelocities(ctx)
    contact_port = plant.get_contact_results_output_port()
    frame_dt = 1.0 / rate
    next_frame = 0.0
    acc: dict = {}
    status, reason = "ok", None
    t = 0.0
    steps = 0
    try:
        while True:
            if t >= next_frame - 1e-9:
                _record(sim, out, t, acc, camera, wrist)
                out["grasping"].append(bool(gripper.grasping))
                acc = {}
                next_frame += frame_dt
            if t >= end - 1e-9:
                break
            set_desired(steps, x)
            t = control_ts[steps + 1]
            simulator.AdvanceTo(t)
            steps += 1
            x = plant.GetPositionsAndVelocities(ctx)
            reason = _divergence(sim, x, t, acc, max_speed, max_penetration, contact_port)
            if reason is not None:
                status = "diverged"
                break
    except RuntimeError as e:  # Drake's solver or geometry failures
        status, reason = "diverged", drake_message(e)
    wall = time.perf_counter() - wall0
    out.update(
        {
            "status": status,
            "reason": reason,
            "sim_time_s": float(t),
            "wall_time_s": float(wall),
            "rate_hz": rate,
            "time_step": sim.time_step,
            "image_width": int(camera["width"]) if camera else 0,
            "image_height": int(camera["height"]) if camera else 0,
            "wrist_image_width": int(wrist["width"]) if wrist else 0,
            "wrist_image_height": int(wrist["height"]) if wrist else 0,
            "control_steps": steps,
        }
    )
    return out
