"""Time parameterisation of joint paths with toppra (reached from Rust as ``timing.toppra``).

A geometric path of joint waypoints is interpolated, with the cumulative Euclidean joint distance between
waypoints as path parameter, by a shape-preserving piecewise cubic (scipy's ``PchipInterpolator``, the default)
or a cubic spline (``interpolation: "cubic"``, toppra's ``SplineInterpolator``), then time-parameterised by TOPP-RA under per-joint velocity and acceleration limits, rest to rest, with the
``ParametrizeConstAccel`` parametriser, and sampled at a fixed period.

Why PCHIP: between two waypoints every joint stays between its two waypoint values (the interpolant is
monotone on each interval and flat at local extrema), so a path whose waypoints are within the joint limits
stays within them, and the executed path stays inside the axis-aligned box of each straight edge the
collision checker checked. A cubic spline overshoots near sharp turns and waypoints on a joint limit (IK
solutions clamped there), which leaves the limits. PCHIP is C1: its second derivative jumps at waypoints,
so toppra's grid (constraints hold at grid points) is best dense; the caller checks and slows down.

Units: radians, rad/s, rad/s^2, seconds. Infeasible problems are a ``status``, not an exception; malformed
requests (wrong shapes, non-finite or non-positive values) raise ``ValueError``: they are faults of the caller.
"""

from __future__ import annotations

import math
import time

import numpy as np

class _PchipPath:
    """A toppra geometric path through ``waypoints`` at path positions ``ss`` (PCHIP per joint)."""

    def __init__(self, ss: np.ndarray, waypoints: np.ndarray) -> None:
        from scipy.interpolate import PchipInterpolator

        self.ss_waypoints = ss
        self._q_waypoints = waypoints
        self._p = PchipInterpolator(ss, waypoints, axis=0, extrapolate=True)
        self._pd = self._p.derivative()
        self._pdd = self._pd.derivative()

    def __call__(self, path_positions, order: int = 0):
        if order == 0:
            return self._p(path_positions)
        if order == 1:
            return self._pd(path_positions)
        if order == 2:
            return self._pdd(path_positions)
        raise ValueError(f"Invalid order {order}")

    @property
    def dof(self) -> int:
        return int(self._q_waypoints.shape[1])

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.ss_waypoints[0], self.ss_waypoints[-1]])

    @property
    def waypoints(self):
        return self.ss_waypoints, self._q_waypoints


# Consecutive waypoints closer than this (Euclidean, radians) are merged: the spline needs a strictly
# increasing path parameter.
DUPLICATE_TOLERANCE_RAD = 1e-12


def _vector(request: dict, key: str, dof: int) -> np.ndarray:
    if key not in request:
        raise ValueError(f"request.{key}: missing")
    value = np.asarray(request[key], dtype=float)
    if value.shape != (dof,):
        raise ValueError(f"request.{key}: expected {dof} values, got shape {value.shape}")
    if not np.all(np.isfinite(value)) or np.any(value <= 0.0):
        raise ValueError(f"request.{key}: every limit must be finite and positive, got {value.tolist()}")
    return value


def _result(status: str, message: str, t, q, qd, qdd, duration: float, gridpoints: int) -> dict:
    return {
        "status": status,
        "message": message,
        "t": [float(x) for x in t],
        "q": np.asarray(q, dtype=float).tolist(),
        "qd": np.asarray(qd, dtype=float).tolist(),
        "qdd": np.asarray(qdd, dtype=float).tolist(),
        "duration": float(duration),
        "gridpoints": int(gridpoints),
    }


def toppra(request: dict) -> dict:
    """Time-parameterises a joint path, rest to rest.

    ``request``: ``waypoints`` (list of joint vectors, at least one), ``vel_limits`` and ``acc_limits``
    (one positive value per joint, symmetric), ``dt`` (sampling period, s, default 0.01), ``gridpoints``
    (number of TOPP-RA grid points, evenly spaced along the path; ``None`` or 0 lets toppra propose a grid
    with at least 100 points), ``interpolation`` (``"pchip"``, the default, or ``"cubic"``) and ``time_scale`` (>= 1: the toppra result is slowed down uniformly by this
    factor before sampling, default 1).

    Returns ``{status, message, t, q, qd, qdd, duration, gridpoints, timings}``: ``status`` is ``"ok"`` or
    ``"infeasible"``; samples are at ``t = i * dt`` for ``i = 0..ceil(duration / dt)``; samples after the end
    of motion hold the last waypoint at rest, so the last sample is exactly the last waypoint. ``timings``
    (successful calls) holds the seconds spent setting up (``setup_s``, the first call includes importing
    toppra), solving (``solve_s``) and sampling (``sample_s``).
    """
    start = time.perf_counter()
    import toppra as ta  # imported here so that importing this module stays cheap
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    if "waypoints" not in request:
        raise ValueError("request.waypoints: missing")
    waypoints = np.asarray(request["waypoints"], dtype=float)
    if waypoints.ndim != 2 or waypoints.shape[0] < 1 or waypoints.shape[1] < 1:
        raise ValueError(f"request.waypoints: expected a list of joint vectors, got shape {waypoints.shape}")
    if not np.all(np.isfinite(waypoints)):
        raise ValueError("request.waypoints: non-finite value")
    dof = waypoints.shape[1]
    vel = _vector(request, "vel_limits", dof)
    acc = _vector(request, "acc_limits", dof)
    dt = float(request.get("dt", 0.01) or 0.01)
    if not math.isfinite(dt) or dt <= 0.0:
        raise ValueError(f"request.dt: must be finite and positive, got {dt}")
    time_scale = float(request.get("time_scale", 1.0) or 1.0)
    if not math.isfinite(time_scale) or time_scale < 1.0:
        raise ValueError(f"request.time_scale: must be finite and >= 1, got {time_scale}")
    interpolation = request.get("interpolation") or "pchip"
    if interpolation not in ("pchip", "cubic"):
        raise ValueError(f"request.interpolation: expected 'pchip' or 'cubic', got {interpolation!r}")
    n_grid = request.get("gridpoints")
    n_grid = int(n_grid) if n_grid else 0
    if n_grid == 1 or n_grid < 0:
        raise ValueError(f"request.gridpoints: need at least 2 grid points (or 0 for toppra's choice), got {n_grid}")

    steps = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    keep = np.concatenate([[True], steps > DUPLICATE_TOLERANCE_RAD])
    path_points = waypoints[keep]
    if path_points.shape[0] == 1:
        zeros = np.zeros((1, dof))
        return _result("ok", "a single configuration: no motion", [0.0], waypoints[-1:], zeros, zeros, 0.0, 0)
    ss = np.concatenate([[0.0], np.cumsum(steps[steps > DUPLICATE_TOLERANCE_RAD])])

    if interpolation == "pchip" and path_points.shape[0] >= 2:
        path = _PchipPath(ss, path_points)
    else:
        path = ta.SplineInterpolator(ss, path_points)
    constraints = [
        constraint.JointVelocityConstraint(np.stack([-vel, vel], axis=1)),
        constraint.JointAccelerationConstraint(np.stack([-acc, acc], axis=1)),
    ]
    grid = np.linspace(0.0, ss[-1], n_grid) if n_grid else None
    if isinstance(path, _PchipPath):
        if grid is None:
            grid = np.asarray(ta.interpolator.propose_gridpoints(path), dtype=float)
        # PCHIP's second derivative jumps at waypoints: constrain both sides of each (a grid point on the
        # waypoint sees the interval after it, one just before it the interval before).
        eps = 1e-6 * ss[-1]
        grid = np.unique(np.concatenate([grid, ss, np.clip(ss[1:] - eps, 0.0, None)]))
    instance = algo.TOPPRA(constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    timings = {"setup_s": time.perf_counter() - start}
    instance.compute_parameterization(0.0, 0.0)
    timings["solve_s"] = time.perf_counter() - start - timings["setup_s"]
    data = instance.problem_data
    used_grid = len(instance.gridpoints)
    if data.return_code != algo.ParameterizationReturnCode.Ok or data.sd_vec is None:
        return _result(
            "infeasible", f"toppra could not parameterise the path: {data.return_code}", [], [], [], [], 0.0, used_grid
        )

    # The constant-acceleration parametrisation (as toppra's ParametrizeConstAccel), evaluated vectorised:
    # between grid points s_i, s_{i+1} the path acceleration u_i is constant.
    grid_s = np.asarray(data.gridpoints, dtype=float)
    sd = np.maximum(np.asarray(data.sd_vec, dtype=float), 0.0)
    ds = np.diff(grid_s)
    u = 0.5 * (sd[1:] ** 2 - sd[:-1] ** 2) / ds
    grid_t = np.concatenate([[0.0], np.cumsum(2.0 * ds / (sd[:-1] + sd[1:]))])
    duration0 = float(grid_t[-1])
    duration = duration0 * time_scale
    n = int(math.ceil(duration / dt - 1e-9))
    t = np.arange(n + 1) * dt
    tau = t / time_scale
    moving = tau < duration0
    idx = np.clip(np.searchsorted(grid_t, tau, side="right") - 1, 0, len(u) - 1)
    h = np.clip(tau - grid_t[idx], 0.0, None)
    s_vel = sd[idx] + h * u[idx]
    s_pos = np.minimum(grid_s[idx] + h * sd[idx] + 0.5 * h**2 * u[idx], grid_s[-1])
    q = np.asarray(path(s_pos), dtype=float)
    q_s = np.asarray(path(s_pos, 1), dtype=float)
    q_ss = np.asarray(path(s_pos, 2), dtype=float)
    qd = q_s * s_vel[:, None] / time_scale
    qdd = (q_ss * (s_vel**2)[:, None] + q_s * u[idx][:, None]) / time_scale**2
    # After the end of motion the arm rests at the last waypoint (exactly, not the spline's rounding of it).
    q[~moving] = waypoints[-1]
    qd[~moving] = 0.0
    qdd[~moving] = 0.0
    timings["sample_s"] = time.perf_counter() - start - timings["setup_s"] - timings["solve_s"]
    out = _result("ok", "", t, q, qd, qdd, duration, used_grid)
    out["timings"] = timings
    return out
