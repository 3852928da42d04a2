"""Tests of knowdemo_bridge.timing (toppra time parameterisation)."""

import json
import pathlib
import sys

import numpy as np
import pytest

# The package next to these tests wins over any installed copy (as in the embedded bridge).
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from knowdemo_bridge import timing  # noqa: E402

LO = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
HI = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
VEL = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
ACC = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])


def smooth_path(seed: int, n: int = 50) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)[:, None]
    freq = rng.uniform(0.3, 1.2, 7)
    phase = rng.uniform(0.0, 2 * np.pi, 7)
    return (LO + HI) / 2 + 0.6 * (HI - LO) / 2 * np.sin(2 * np.pi * freq * s + phase)


def request(waypoints, **extra) -> dict:
    # Through JSON, as the Rust bridge sends it.
    return json.loads(
        json.dumps(
            {
                "waypoints": np.asarray(waypoints).tolist(),
                "vel_limits": VEL.tolist(),
                "acc_limits": ACC.tolist(),
                "dt": 0.01,
                "gridpoints": None,
                **extra,
            }
        )
    )


def test_50_waypoints_are_timed_rest_to_rest_ending_on_the_last_waypoint():
    wp = smooth_path(0)
    out = timing.toppra(request(wp))
    json.dumps(out)  # the response is JSON-serialisable
    assert out["status"] == "ok"
    t, q, qd, qdd = (np.array(out[k]) for k in ("t", "q", "qd", "qdd"))
    assert q.shape == qd.shape == qdd.shape == (len(t), 7)
    np.testing.assert_allclose(t, np.arange(len(t)) * 0.01, atol=1e-12)
    assert t[-1] >= out["duration"] > t[-2]
    np.testing.assert_allclose(q[0], wp[0], atol=1e-12)
    assert np.array_equal(q[-1], wp[-1])
    assert np.all(qd[-1] == 0.0) and np.allclose(qd[0], 0.0, atol=1e-12)
    # toppra may exceed its limits slightly between grid points (the Rust side slows down to fix that).
    assert np.max(np.abs(qd) / VEL) < 1.02
    assert np.max(np.abs(qdd) / ACC) < 1.05
    # Near time-optimal: a limit is reached somewhere.
    assert max(np.max(np.abs(qd) / VEL), np.max(np.abs(qdd) / ACC)) > 0.97
    # Positions follow the velocities (trapezoid rule within the acceleration bound).
    residual = np.diff(q, axis=0) - 0.01 * (qd[1:] + qd[:-1]) / 2
    assert np.all(np.abs(residual) <= 1.05 * ACC * 0.01**2 / 4 + 1e-9)


def test_time_scale_slows_down_uniformly():
    wp = smooth_path(1)
    base = timing.toppra(request(wp, gridpoints=100))
    slow = timing.toppra(request(wp, gridpoints=100, time_scale=2.0))
    assert slow["duration"] == pytest.approx(2.0 * base["duration"], rel=1e-12)
    qd_ratio = np.max(np.abs(slow["qd"])) / np.max(np.abs(base["qd"]))
    qdd_ratio = np.max(np.abs(slow["qdd"])) / np.max(np.abs(base["qdd"]))
    assert qd_ratio == pytest.approx(0.5, rel=0.02)
    assert qdd_ratio == pytest.approx(0.25, rel=0.05)
    # The evenly spaced grid plus both sides of every waypoint (PCHIP).
    assert base["gridpoints"] >= 100


def test_duplicate_and_single_waypoints():
    wp = smooth_path(2, 5)
    doubled = np.repeat(wp, 2, axis=0)
    out = timing.toppra(request(doubled))
    assert out["status"] == "ok"
    assert np.array_equal(np.array(out["q"][-1]), wp[-1])
    single = timing.toppra(request([wp[0], wp[0]]))
    assert single["status"] == "ok"
    assert single["t"] == [0.0]
    assert single["q"] == [wp[0].tolist()]


@pytest.mark.parametrize(
    "change, field",
    [
        ({"vel_limits": [1.0] * 6}, "vel_limits"),
        ({"acc_limits": [0.0] * 7}, "acc_limits"),
        ({"dt": -0.01}, "dt"),
        ({"time_scale": 0.5}, "time_scale"),
        ({"gridpoints": 1}, "gridpoints"),
    ],
)
def test_malformed_requests_raise_naming_the_field(change, field):
    with pytest.raises(ValueError, match=f"request.{field}"):
        timing.toppra({**request(smooth_path(3, 4)), **change})


def test_missing_and_non_finite_waypoints_raise():
    with pytest.raises(ValueError, match="request.waypoints"):
        timing.toppra({"vel_limits": VEL.tolist(), "acc_limits": ACC.tolist()})
    wp = smooth_path(4, 4)
    wp[2, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        timing.toppra(request(wp))


def test_pchip_path_stays_within_the_waypoints_at_a_joint_limit():
    # Joint 4 runs into its upper limit, stays there (IK solutions clamped at the limit) and turns back
    # sharply: a cubic spline overshoots past the limit, the default PCHIP path does not.
    n = 12
    wp = np.tile((LO + HI) / 2, (n, 1))
    hi = HI[3]
    wp[:, 3] = np.concatenate([np.linspace(hi - 0.6, hi, 4), np.full(4, hi), np.linspace(hi, hi - 0.6, 4)])
    wp[:, 0] = np.linspace(-0.5, 0.5, n)
    for interpolation, overshoots in (("cubic", True), ("pchip", False)):
        out = timing.toppra(request(wp, gridpoints=60, interpolation=interpolation))
        assert out["status"] == "ok"
        q = np.asarray(out["q"])
        assert (np.max(q[:, 3]) > hi + 1e-6) == overshoots, interpolation
    with pytest.raises(ValueError, match="interpolation"):
        timing.toppra(request(wp, interpolation="linear"))
