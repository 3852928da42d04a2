"""Batched kinematics of the Panda with Pinocchio: forward kinematics, frame Jacobians, pose IK."""

from __future__ import annotations

import math

import numpy as np

from .robot import ARM_JOINTS, panda


def fk(frames: list[str], q: np.ndarray) -> np.ndarray:
    """World-from-frame poses: ``(N, F, 4, 4)`` for ``frames`` at each of the ``N`` configurations."""
    import pinocchio as pin

    robot = panda()
    q = robot.full_q(q)
    ids = [robot.frame_id(f) for f in frames]
    out = np.empty((q.shape[0], len(ids), 4, 4))
    model, data = robot.model, robot.data
    forward, update, placements = pin.forwardKinematics, pin.updateFramePlacement, data.oMf
    for n in range(q.shape[0]):
        forward(model, data, q[n])
        for k, fid in enumerate(ids):
            update(model, data, fid)
            out[n, k] = placements[fid].homogeneous
    return out


def jacobian(frame: str, q: np.ndarray) -> np.ndarray:
    """Frame Jacobians ``(N, 6, nq)`` in the LOCAL_WORLD_ALIGNED convention (linear rows first)."""
    import pinocchio as pin

    robot = panda()
    q = robot.full_q(q)
    fid = robot.frame_id(frame)
    out = np.empty((q.shape[0], 6, robot.nq))
    for n in range(q.shape[0]):
        pin.computeJointJacobians(robot.model, robot.data, q[n])
        pin.updateFramePlacements(robot.model, robot.data)
        out[n] = pin.getFrameJacobian(robot.model, robot.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return out


#: How far (rad) IK solutions stay inside the arm's position limits.
LIMIT_MARGIN_RAD = 0.01

#: With ``stall=True`` a solve stops as unsolved once, after ``STALL_AFTER`` iterations, its error is above
#: ``STALL_RATIO`` times the error ``STALL_WINDOW`` iterations earlier. A target held off by a joint limit
#: plateaus while the full budget runs (200 iterations); the planner's projections onto the upright
#: manifold, where a failed solve only rejects one RRT step, stop such solves by this rule (42% fewer
#: iterations over all solves of a Cup-to-Cabinet run, 6 of 3944 converging solves lost, all after a
#: plateau). The planner now runs this solver in Rust (``knowdemo::plan::kinematics``, the same
#: iteration: tests/bridge_kinematics.rs compares the two).
STALL_AFTER = 10
STALL_WINDOW = 5
STALL_RATIO = 0.95


def ik(
    frame: str,
    targets: np.ndarray,
    seeds: np.ndarray,
    max_iters: int = 200,
    tol: float = 1e-4,
    damping: float = 1e-6,
    limit_margin: float = LIMIT_MARGIN_RAD,
    stall: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Damped-least-squares 6-D pose IK of the arm joints within joint limits (kept ``limit_margin`` rad
    inside them, so that a trajectory timed through the solutions does not overshoot a limit). With
    ``stall``, a solve whose error stalls (see ``STALL_RATIO``) stops early, unsolved.

    ``targets``: ``(N, 4, 4)`` world-from-frame poses; ``seeds``: ``(N, 7)`` or ``(N, 9)``. Returns
    ``(q (N, 9), solved (N,) bool, error (N,))`` where error is the norm of the 6-D log error (metres and
    radians mixed, as usual for this method). Unsolved targets are a result, not an exception.
    """
    robot = panda()
    targets = np.asarray(targets, dtype=np.float64)
    if targets.ndim != 3 or targets.shape[1:] != (4, 4):
        raise ValueError(f"targets must have shape (N, 4, 4), got {targets.shape}")
    seeds = robot.full_q(seeds)
    if seeds.shape[0] != targets.shape[0]:
        raise ValueError(f"{targets.shape[0]} targets but {seeds.shape[0]} seeds")
    return _solve(robot, frame, targets, seeds, False, max_iters, tol, damping, limit_margin, stall)


def _solve(robot, frame, targets, seeds, chained, max_iters, tol, damping, limit_margin, stall):
    """The solves of :func:`ik` (``chained=False``: one per target from its seed) and of
    :func:`ik_sequence` (``chained=True``: from ``seeds[0]``, then each from the previous solution, ending
    at the first unsolved target, the rest reported unsolved there with infinite error)."""
    import pinocchio as pin

    model, data = robot.model, robot.data
    fid = robot.frame_id(frame)
    lower, upper = robot.lower.copy(), robot.upper.copy()
    lower[:7] += limit_margin
    upper[:7] -= limit_margin
    count = targets.shape[0]
    qs = np.empty((count, robot.nq))
    solved = np.zeros(count, dtype=bool)
    errors = np.empty(count)
    damped = damping * np.eye(6)
    local = pin.ReferenceFrame.LOCAL
    jacobians, placement, frame_jacobian = pin.computeJointJacobians, pin.updateFramePlacement, pin.getFrameJacobian
    log6, jlog6, solve = pin.log6, pin.Jlog6, np.linalg.solve
    history = []
    q = seeds[0] if seeds.shape[0] else None
    for n in range(count):
        target = pin.SE3(targets[n][:3, :3], targets[n][:3, 3])
        q = np.minimum(np.maximum(q if chained else seeds[n], lower), upper)
        err_norm = np.inf
        history.clear()
        for it in range(max_iters):
            # The joint Jacobians' pass computes the joint placements too (as forwardKinematics does).
            jacobians(model, data, q)
            current_from_target = placement(model, data, fid).actInv(target)
            err = log6(current_from_target).vector
            err_norm = math.sqrt(err.dot(err))
            if err_norm < tol:
                solved[n] = True
                break
            if stall and it >= STALL_AFTER and err_norm > STALL_RATIO * history[it - STALL_WINDOW]:
                break
            history.append(err_norm)
            J = -jlog6(current_from_target.inverse()) @ frame_jacobian(model, data, fid, local)[:, :7]
            dq = -J.T @ solve(J @ J.T + damped, err)
            # The arm joints are revolute: integration is addition.
            q = q.copy()
            q[:7] += dq
            q = np.minimum(np.maximum(q, lower), upper)
        qs[n] = q
        errors[n] = err_norm
        if chained and not solved[n]:
            qs[n + 1 :] = q
            errors[n + 1 :] = np.inf
            break
    return qs, solved, errors


def ik_sequence(
    frame: str,
    targets: np.ndarray,
    seed: np.ndarray,
    max_iters: int = 100,
    tol: float = 1e-4,
    stop_at_failure: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sequential IK along a path of poses: each solve starts from the previous solution (the first from
    ``seed``), as interaction waypoints need. Returns ``(q (N, 9), solved (N,), error (N,))``. By default
    the first unsolved target ends the sequence (the rest are reported unsolved at the last solution, with
    infinite error): a path with a gap is unusable, and failing solves are the expensive ones. With
    ``stop_at_failure=False`` the rest are still attempted from the last solution."""
    targets = np.asarray(targets, dtype=np.float64)
    if targets.ndim != 3 or targets.shape[1:] != (4, 4):
        raise ValueError(f"targets must have shape (N, 4, 4), got {targets.shape}")
    robot = panda()
    current = robot.full_q(np.asarray(seed, dtype=np.float64).reshape(1, -1))
    if stop_at_failure:
        return _solve(robot, frame, targets, current, True, max_iters, tol, 1e-6, LIMIT_MARGIN_RAD, False)
    qs = np.empty((targets.shape[0], robot.nq))
    solved = np.zeros(targets.shape[0], dtype=bool)
    errors = np.empty(targets.shape[0])
    for n in range(targets.shape[0]):
        q, ok, err = ik(frame, targets[n : n + 1], current, max_iters=max_iters, tol=tol)
        qs[n], solved[n], errors[n] = q[0], ok[0], err[0]
        current = q
    return qs, solved, errors


def chain(request: dict) -> dict:
    """The arm's kinematic chain as Pinocchio built it from the prepared URDF, for the planner's own
    forward kinematics and IK in Rust (``knowdemo::plan::kinematics``): the placement of each arm joint in
    its parent joint's frame at zero angle, its unit axis in its own frame and its position limits, then
    the placement of ``request["frame"]`` (Rust's ``robot::TCP_FRAME``) in the last arm joint's frame.
    Placements are row-major 4x4 lists. Raises ValueError when the arm is not a serial chain of revolute
    joints ending in that frame."""
    robot = panda()
    model = robot.model
    frame = str(request["frame"])
    fid = robot.frame_id(frame)
    joints = []
    for k, name in enumerate(ARM_JOINTS, start=1):
        jid = model.getJointId(name)
        if jid != k or model.parents[jid] != k - 1:
            raise ValueError(f"joint {name!r} is not link {k} of a serial chain from the base")
        jm = model.joints[jid]
        short = jm.shortname()
        axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
        if short in axes:
            axis = axes[short]
        elif short == "JointModelRevoluteUnaligned":
            axis = tuple(float(a) for a in np.asarray(jm.axis).reshape(3))
        else:
            raise ValueError(f"joint {name!r} is a {short}, not a revolute joint")
        iq = model.idx_qs[jid]
        joints.append(
            {
                "name": name,
                "parent_from_joint": [float(x) for x in model.jointPlacements[jid].homogeneous.reshape(-1)],
                "axis": list(axis),
                "lower": float(model.lowerPositionLimit[iq]),
                "upper": float(model.upperPositionLimit[iq]),
            }
        )
    f = model.frames[fid]
    parent = f.parentJoint if hasattr(f, "parentJoint") else f.parent
    if parent != len(ARM_JOINTS):
        raise ValueError(f"frame {frame!r} is not attached to the last arm joint")
    return {
        "frame": frame,
        "joints": joints,
        "joint_from_frame": [float(x) for x in f.placement.homogeneous.reshape(-1)],
    }
