"""Closed-loop policy rollouts in Drake (``knowdemo evaluate``): the plant, controllers and recording of
:mod:`knowdemo_bridge.simulate`, driven by a policy's actions instead of a planned trajectory.

A session (:func:`start`) builds the plant of the request's scene at x0 (``layout``, the arm at ``q0``, the
fingers at ``width0 / 2``) and connects to the policy. Each control step (period ``1 / control_hz``) builds
the observation from the simulated state, takes the next action of the current action chunk (asking the
policy for a new chunk when it is used up), and applies it through the rollouts' controllers for one period:
the arm's joint PD tracks the target interpolated linearly from the previous target, updated every
``control_dt``; the gripper command goes to :class:`knowdemo_bridge.simulate.ForceGripper` (close: the force
grasp; open: the largest opening). Rust drives the session in chunks of steps (:func:`advance`), checks the
monitors on the frames so far, and ends it (:func:`close`).

The observation (the export's openpi mapping, see docs/training.md): ``observation/state`` float32 ``[8]``
(``panda_joint1..7`` rad, the finger distance m), ``observation/environment_state`` float32 ``[7 n]`` (per
object of ``environment_objects``, in that order: its world position, m, and orientation quaternion x, y, z,
w with w >= 0; zeros for an object the layout leaves out), ``observation/image`` uint8 ``[H, W, 3]`` from the
request's camera when ``images`` is set, ``observation/wrist_image`` uint8 ``[H, W, 3]`` from the request's
``wrist_camera`` (at the TCP pose of the observation) when ``images`` is set and the request has one, and
``prompt`` (the task instruction). Actions (``action``):
``joint_position`` ``[8]`` (7 joint targets, rad, and ``gripper_close``, >= 0.5 closes) or ``eef_delta``
``[7]`` (the TCP's position increment, m, and rotation vector, rad, both in the base frame, from the TCP
pose at the observation; then ``gripper_close``), solved to joint targets by damped least squares. A reply
is one action ``[D]`` or a chunk ``[H, D]`` under ``actions``; every action of a chunk is applied before the
policy is asked again.

Policies (``policy``): ``{"kind": "actions", "actions": [[...], ...]}`` (a fixed stream, the replay of a
dataset; it ends when used up) or ``{"kind": "websocket", "uri", "open_timeout_s", "reply_timeout_s"}``
(openpi's protocol, :mod:`knowdemo_bridge.policy_wire`).

Frames are recorded at ``rate_hz`` as :func:`knowdemo_bridge.simulate.simulate` records them, plus the
gripper command in force (``gripper_close``). A session ends (``end``) with ``policy_end`` (the action
stream is used up), ``policy:<key>`` (no usable action: ``unreachable``, ``disconnected``, ``timeout``,
``server_error``, ``bad_reply``, ``bad_action:shape``, ``bad_action:non_finite``), ``diverged`` (as in the
rollouts), or ``max_steps`` (``max_steps`` control steps applied). :func:`advance` with ``hold`` keeps the
last targets without asking the policy (settling after the goals hold).

JSON calls (``knowdemo_ffi::json::call``, module ``closed_loop``): :func:`start`, :func:`advance`,
:func:`close`.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from . import scene as scene_mod
from . import simulate as sim_mod
from .policy_wire import PolicyFailure, WebsocketPolicy

#: Damped least-squares IK of ``eef_delta`` actions: iterations, damping (dimensionless), and the pose
#: error (m, rad) at which it stops.
IK_ITERATIONS = 20
IK_DAMPING = 1e-3
IK_TOLERANCE = 1e-6

_SESSIONS: dict = {}
_IDS = itertools.count(1)

ACTION_DIM = {"joint_position": 8, "eef_delta": 7}


class _Stream:
    """A fixed action stream (the replay policy)."""

    def __init__(self, actions):
        self.actions = np.asarray(actions, float)
        self.used = False

    def infer(self, obs: dict) -> dict | None:
        if self.used:
            return None
        self.used = True
        return {"actions": self.actions}

    def close(self) -> None:
        pass


def _policy(spec: dict):
    kind = spec["kind"]
    if kind == "actions":
        return _Stream(spec["actions"])
    if kind == "websocket":
        return WebsocketPolicy(spec["uri"], float(spec["open_timeout_s"]), float(spec["reply_timeout_s"]))
    raise ValueError(f"policy kind {kind!r}: expected actions or websocket")


def _chunk(reply: dict, dim: int) -> np.ndarray:
    """The reply's action chunk ``[H, dim]``, checked."""
    if "actions" not in reply:
        raise PolicyFailure("bad_reply", f"no `actions` in the reply (keys {sorted(map(str, reply))})")
    try:
        a = np.asarray(reply["actions"], dtype=float)
    except (TypeError, ValueError) as e:
        raise PolicyFailure("bad_action:shape", f"actions are not numbers: {e}") from None
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != dim or a.shape[0] == 0:
        raise PolicyFailure("bad_action:shape", f"actions of shape {list(np.shape(reply['actions']))}, expected [{dim}] or [H, {dim}]")
    if not np.isfinite(a).all():
        raise PolicyFailure("bad_action:non_finite", "actions hold NaN or infinity")
    return a


class Session:
    """One closed-loop episode: the plant at x0, the policy, the controllers and the recording."""

    def __init__(self, request: dict):
        # a policy that sees images gets them recorded too (the renderer is built for both)
        request = {**request, "render": bool(request["render"] or request["images"])}
        self.request = request
        self.wall = 0.0
        self.policy_wall = 0.0
        self.sim = sim_mod._sim_for(request)
        self.end = None
        self.policy = None
        b = self.sim.built
        plant = b.plant
        self.action = request["action"]
        if self.action not in ACTION_DIM:
            raise ValueError(f"action {self.action!r}: expected joint_position or eef_delta")
        self.dim = ACTION_DIM[self.action]
        self.period = 1.0 / float(request["control_hz"])
        control_dt = float(request["control_dt"])
        self.substeps = max(1, int(round(self.period / control_dt)))
        self.max_steps = int(request["max_steps"])
        self.images = bool(request["images"])
        self.prompt = str(request["prompt"])
        self.environment_objects = [str(e) for e in request.get("environment_objects", [])]
        self.environment_joints = [str(j) for j in request.get("environment_joints", [])]
        self.max_width = float(request["gripper_max_width_m"])
        self.max_speed = float(request["max_speed"])
        self.max_penetration = float(request["max_penetration_m"])
        self.frame_dt = 1.0 / float(request["rate_hz"])
        q0 = [float(v) for v in request["q0"]]
        width0 = min(max(float(request["width0"]), 0.0), self.max_width)
        sim_mod.set_x0(self.sim, request, q0, width0)
        self.camera = sim_mod.request_camera(self.sim, request)
        self.obs_camera = request.get("camera") or b.spec.camera
        self.wrist = sim_mod.request_wrist_camera(request)
        self.out = sim_mod.new_streams()
        self.out["gripper_close"] = []
        self.port = plant.get_desired_state_input_port(b.robot)
        n_act = len(self.sim.actuated)
        self.arm_slot = [self.sim.actuated.index(int(j.index())) for j in self.sim.arm]
        self.arm_vslot = [n_act + s for s in self.arm_slot]
        self.xd = np.zeros(2 * n_act)
        self.gripper = sim_mod.ForceGripper(request, self.sim, width0)
        self.close_cmd = False
        self.target = np.asarray(q0, float)
        self.chunk = []
        self.steps = 0
        self.t = 0.0
        self.next_frame = 0.0
        self.acc: dict = {}
        #: frames already handed to Rust
        self.sent = 0
        self.contact_port = plant.get_contact_results_output_port()
        self.ik_context = plant.CreateDefaultContext() if self.action == "eef_delta" else None
        self._set_desired(self.target, np.zeros(7))
        from pydrake.systems.analysis import Simulator

        self.simulator = Simulator(b.diagram, b.context)
        self.simulator.Initialize()
        t0 = time.perf_counter()
        try:
            self.policy = _policy(request["policy"])
        except PolicyFailure as e:
            self.end = {"kind": f"policy:{e.key}", "detail": e.detail}
        self.policy_wall += time.perf_counter() - t0
        self._record()

    # -- state and observation ---------------------------------------------------------------------------

    def _qpos(self):
        return self.sim.built.plant.GetPositions(self.sim.built.plant_context)

    def arm_q(self) -> np.ndarray:
        ctx = self.sim.built.plant_context
        return np.array([j.get_angle(ctx) for j in self.sim.arm])

    def width(self) -> float:
        ctx = self.sim.built.plant_context
        return float(sum(j.get_translation(ctx) for j in self.sim.fingers))

    def environment_state(self) -> np.ndarray:
        """The poses of ``environment_objects``: per object x, y, z (m) and the quaternion x, y, z, w (w >= 0);
        seven zeros for an object the layout leaves out (the scene's presence variation)."""
        b = self.sim.built
        out = []
        for eid in self.environment_objects:
            if eid not in b.roots:
                out.extend([0.0] * 7)
                continue
            X = b.plant.EvalBodyPoseInWorld(b.plant_context, b.roots[eid])
            q = X.rotation().ToQuaternion()
            quat = np.array([q.x(), q.y(), q.z(), q.w()])
            if quat[3] < 0:
                quat = -quat
            out.extend([*X.translation(), *quat])
        joints = dict(self.sim.entity_joints)
        for name in self.environment_joints:
            joint = joints.get(name)
            out.append(float(joint.GetOnePosition(b.plant_context)) if joint is not None else 0.0)
        return np.array(out, dtype=np.float32)

    def observation(self) -> dict:
        obs = {
            "observation/state": np.array([*self.arm_q(), self.width()], dtype=np.float32),
            "observation/environment_state": self.environment_state(),
            "prompt": self.prompt,
        }
        if self.images:
            rgb = scene_mod.render_rgb(self.sim.built, self.obs_camera, self.sim.clip_m)
            obs["observation/image"] = np.ascontiguousarray(rgb, dtype=np.uint8)
            if self.wrist is not None:
                ctx = self.sim.built.plant_context
                camera = sim_mod.wrist_camera_at(self.wrist, self.sim.tcp.CalcPoseInWorld(ctx))
                rgb = scene_mod.render_rgb(self.sim.built, camera, self.sim.clip_m)
                obs["observation/wrist_image"] = np.ascontiguousarray(rgb, dtype=np.uint8)
        return obs

    # -- control -----------------------------------------------------------------------------------------

    def _set_desired(self, q, qd) -> None:
        self.xd[self.arm_slot] = q
        self.xd[self.arm_vslot] = qd
        width = 0.0 if self.close_cmd else self.max_width
        self.gripper.command(self.xd, self._qpos(), width, self.close_cmd)
        self.port.FixValue(self.sim.built.plant_context, self.xd)

    def _joint_target(self, a: np.ndarray) -> np.ndarray:
        if self.action == "joint_position":
            return np.asarray(a[:7], float)
        return self._ik(a[:3], a[3:6])

    def _ik(self, dp, rv) -> np.ndarray:
        """Joint targets putting the TCP at its current pose moved by ``dp`` (m) and turned by the rotation
        vector ``rv`` (rad), both in the base frame; damped least squares from the current configuration."""
        from pydrake.common.eigen_geometry import AngleAxis
        from pydrake.math import RotationMatrix
        from pydrake.multibody.tree import JacobianWrtVariable

        b = self.sim.built
        plant, tcp = b.plant, self.sim.tcp
        ctx = self.ik_context
        plant.SetPositions(ctx, self._qpos())
        X = tcp.CalcPoseInWorld(b.plant_context)
        p_goal = X.translation() + np.asarray(dp, float)
        angle = float(np.linalg.norm(rv))
        R_delta = RotationMatrix(AngleAxis(angle, np.asarray(rv, float) / angle)) if angle > 1e-12 else RotationMatrix()
        R_goal = R_delta.multiply(X.rotation())
        qi = [int(j.position_start()) for j in self.sim.arm]
        vi = [int(j.velocity_start()) for j in self.sim.arm]
        world = plant.world_frame()
        for _ in range(IK_ITERATIONS):
            Xc = tcp.CalcPoseInWorld(ctx)
            R_err = R_goal.multiply(Xc.rotation().inverse())
            aa = R_err.ToAngleAxis()
            err = np.concatenate([aa.axis() * aa.angle(), p_goal - Xc.translation()])
            if np.linalg.norm(err) < IK_TOLERANCE:
                break
            J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, tcp, np.zeros(3), world, world)[:, vi]
            dq = J.T @ np.linalg.solve(J @ J.T + IK_DAMPING * np.eye(6), err)
            q = plant.GetPositions(ctx)
            q[qi] += dq
            plant.SetPositions(ctx, q)
        return plant.GetPositions(ctx)[qi].copy()

    def _next_action(self):
        """The next action of the chunk (asking the policy for a new one when used up), or None with
        ``self.end`` set."""
        if not self.chunk:
            t0 = time.perf_counter()
            try:
                reply = self.policy.infer(self.observation())
                if reply is None:
                    self.end = {"kind": "policy_end", "detail": f"{self.steps} actions applied"}
                    return None
                self.chunk = list(_chunk(reply, self.dim))
            except PolicyFailure as e:
                self.end = {"kind": f"policy:{e.key}", "detail": e.detail}
                return None
            finally:
                self.policy_wall += time.perf_counter() - t0
        return self.chunk.pop(0)

    def _record(self) -> None:
        sim_mod._record(self.sim, self.out, self.t, self.acc, self.camera, self.wrist)
        self.out["grasping"].append(bool(self.gripper.grasping))
        self.out["gripper_close"].append(bool(self.close_cmd))
        self.acc = {}
        self.next_frame += self.frame_dt

    def _run_period(self, target: np.ndarray) -> None:
        """One control period towards ``target`` (the gripper at ``self.close_cmd``), recording frames."""
        plant, ctx = self.sim.built.plant, self.sim.built.plant_context
        start = self.target
        qd = (target - start) / self.period
        t_start = self.t
        try:
            for j in range(self.substeps):
                alpha = (j + 1) / self.substeps
                self._set_desired(start + alpha * (target - start), qd)
                self.t = t_start + self.period * alpha
                self.simulator.AdvanceTo(self.t)
                x = plant.GetPositionsAndVelocities(ctx)
                reason = sim_mod._divergence(self.sim, x, self.t, self.acc, self.max_speed, self.max_penetration, self.contact_port)
                if reason is not None:
                    self.end = {"kind": "diverged", "detail": reason}
                    return
                if self.t >= self.next_frame - 1e-9:
                    self._record()
        except RuntimeError as e:  # Drake's solver or geometry failures
            self.end = {"kind": "diverged", "detail": sim_mod.drake_message(e)}
        self.target = target

    def advance(self, steps: int, hold: bool) -> dict:
        """Up to ``steps`` control steps (holding the last targets when ``hold``); returns the frames
        recorded since the previous call and where the session is."""
        wall0 = time.perf_counter()
        start = self.sent
        for _ in range(steps):
            if hold:
                self._run_period(self.target)
                if self.end is not None:
                    break
                continue
            if self.end is not None:
                break
            if self.steps >= self.max_steps:
                self.end = {"kind": "max_steps", "detail": f"{self.steps} control steps"}
                break
            a = self._next_action()
            if a is None:
                break
            try:
                target = self._joint_target(a)
            except (RuntimeError, ValueError, np.linalg.LinAlgError) as e:
                self.end = {"kind": "policy:bad_action:ik", "detail": str(e)}
                break
            self.close_cmd = bool(a[-1] >= 0.5)
            self._run_period(target)
            self.steps += 1
        self.wall += time.perf_counter() - wall0
        n = len(self.out["time_s"])
        self.sent = n
        return {
            "streams": _slice(self.out, start, n),
            "end": self.end,
            "steps": self.steps,
            "sim_time_s": float(self.t),
            "wall_time_s": float(self.wall),
            "policy_wall_s": float(self.policy_wall),
            "rate_hz": 1.0 / self.frame_dt,
            "time_step": self.sim.time_step,
            "image_width": int(self.camera["width"]) if self.camera else 0,
            "image_height": int(self.camera["height"]) if self.camera else 0,
            "wrist_image_width": int(self.wrist["width"]) if self.wrist else 0,
            "wrist_image_height": int(self.wrist["height"]) if self.wrist else 0,
        }

    def close(self) -> None:
        if self.policy is not None:
            self.policy.close()
        built = self.sim.built
        self.sim.__dict__.clear()
        scene_mod.release(built)


def _slice(out: dict, start: int, end: int) -> dict:
    """The streams' frames ``start..end``."""
    part = {k: v[start:end] for k, v in out.items() if isinstance(v, list)}
    part["entities"] = {k: v[start:end] for k, v in out["entities"].items()}
    part["joints"] = {k: v[start:end] for k, v in out["joints"].items()}
    return part


def start(request: dict) -> dict:
    """Starts a session (see the module docstring); returns its id and the frames of x0."""
    session = Session(request)
    sid = next(_IDS)
    _SESSIONS[sid] = session
    reply = session.advance(0, False)
    reply["session"] = sid
    return reply


def advance(request: dict) -> dict:
    """``steps`` more control steps of session ``session`` (``hold``: without the policy)."""
    session = _SESSIONS[int(request["session"])]
    return session.advance(int(request["steps"]), bool(request.get("hold", False)))


def close(request: dict) -> dict:
    """Ends session ``session`` and frees its plant and connection."""
    session = _SESSIONS.pop(int(request["session"]), None)
    if session is not None:
        session.close()
    return {"closed": session is not None}
