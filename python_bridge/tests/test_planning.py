"""knowdemo_bridge.planning against real Drake: conservative-advancement path checks keep the dense-check
guarantee, agree with plain collision checks, and per-state caches and SceneGraph filters change no
robot result."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
# This checkout's bridge, ahead of any other installed copy.
sys.path.insert(0, str(ROOT / "python_bridge"))

from bridge_data import bundled_scene  # noqa: E402
from knowdemo_bridge import planning, scene  # noqa: E402

SCENE = bundled_scene("cup_to_cabinet")
#: The planner's sweep bounds (src/plan/freespace.rs SWEEP_RADII_M) and dense step.
RADII = np.array([1.2, 1.2, 1.0, 0.85, 0.55, 0.45, 0.3])
STEP = 0.005
HOME = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]) + 0.01
UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]) - 0.01
#: The hand low and forward, by the drawer and the cup.
NEAR_DRAWER = np.array([0.0, 0.4, 0.0, -2.0, 0.0, 2.4, 0.785])


@pytest.fixture(scope="module")
def world():
    out = planning.open_world({"scene": SCENE})
    return out["world"]


def reset(wid, **state):
    planning.set_state({"world": wid, "fingers": 0.04, "attached": None, "allowed": [], **state})


class Recorder:
    """Wraps a checker, recording every clearance query (configuration, clearance)."""

    def __init__(self, checker, arm_index):
        self.checker, self.arm_index, self.queries = checker, arm_index, []

    def __getattr__(self, name):
        return getattr(self.checker, name)

    def CalcRobotClearance(self, q, influence):  # noqa: N802 - Drake's name
        c = self.checker.CalcRobotClearance(q, influence)
        d = float(np.min(c.distances())) if c.size() else influence
        self.queries.append((np.asarray(q)[self.arm_index].copy(), min(d, influence)))
        return c


def random_edges(rng, n, near=HOME, spread=1.2):
    a = np.clip(near + rng.uniform(-spread, spread, size=(n, 7)), LOWER, UPPER)
    b = np.clip(near + rng.uniform(-spread, spread, size=(n, 7)), LOWER, UPPER)
    return a, b


def tight_configurations(wid, rng, n, within=0.01):
    """``n`` free configurations near the drawer with a clearance below ``within`` (m)."""
    w = planning._world(wid)
    out = []
    while len(out) < n:
        qs, _ = random_edges(rng, 200, near=NEAR_DRAWER, spread=0.7)
        for q, full in zip(qs, planning._full(w, qs)):
            c = w.checker.CalcRobotClearance(full, within)
            d = float(np.min(c.distances())) if c.size() else within
            if 0.0 < d < within:
                out.append(q)
    return np.asarray(out[:n])


def dense_first_collision(wid, a, b, step):
    """The first colliding configuration of the edge checked every ``step`` of sweep, or None."""
    n = max(1, int(np.ceil(np.sum(RADII * np.abs(b - a)) / step)))
    qs = a + (b - a) * (np.arange(n + 1)[:, None] / n)
    free = planning.check(wid, qs)
    hit = np.flatnonzero(~free)
    return None if hit.size == 0 else qs[hit[0]]


class ExactRadii:
    """Per arm joint, the largest distance from its axis of the collision-geometry vertices of the bodies
    after it (and of a carried object), from Drake's own poses: independent of SweepModel's spheres and
    Pinocchio."""

    BODIES = [f"panda_link{i}" for i in range(1, 8)] + ["panda_hand", "panda_leftfinger", "panda_rightfinger"]

    def __init__(self, wid, attached_points=None):
        from pydrake.geometry import Box, Convex, Mesh

        w = planning._world(wid)
        self.w, self.plant = w, w.plant
        self.ctx = self.plant.CreateDefaultContext()
        inspector = w.checker.model().scene_graph().model_inspector()
        self.points = {}
        for name in self.BODIES:
            body = self.plant.GetBodyByName(name, w.robot)
            pts = []
            for g in self.plant.GetCollisionGeometriesForBody(body):
                shape, X = inspector.GetShape(g), inspector.GetPoseInFrame(g)
                if isinstance(shape, (Convex, Mesh)):
                    h = shape.GetConvexHull()
                    v = np.array([h.vertex(i) for i in range(h.num_vertices())])
                else:
                    assert isinstance(shape, Box)
                    half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
                    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
                pts.append(v @ X.rotation().matrix().T + X.translation())
            self.points[name] = np.concatenate(pts)
        if attached_points is not None:
            self.points["panda_hand"] = np.concatenate([self.points["panda_hand"], attached_points])
        self.joints = [self.plant.GetJointByName(f"panda_joint{i}", w.robot) for i in range(1, 8)]

    def __call__(self, q):
        full = planning._full(self.w, np.asarray([q]))[0]
        self.plant.SetPositions(self.ctx, full)
        world = {}
        for name, p in self.points.items():
            X = self.plant.EvalBodyPoseInWorld(self.ctx, self.plant.GetBodyByName(name, self.w.robot))
            world[name] = p @ X.rotation().matrix().T + X.translation()
        out = np.zeros(7)
        for i, joint in enumerate(self.joints):
            X = joint.frame_on_parent().CalcPoseInWorld(self.ctx)
            axis = X.rotation().matrix() @ joint.revolute_axis()
            distal = np.concatenate([world[n] for n in self.BODIES[i:]])
            out[i] = np.max(np.linalg.norm(np.cross(distal - X.translation(), axis), axis=1))
        return out


def motion_bound(radii_at, delta, h):
    """The test's own bound on any robot point's motion over a parameter step h along a leg with joint
    changes delta, from a configuration with exact axis radii radii_at (as documented in planning)."""
    later = np.array([np.sum(RADII[i + 1 :] * delta[i + 1 :]) for i in range(7)])
    a = np.sum(delta * np.minimum(radii_at, RADII))
    return min(a * h + 0.5 * np.sum(delta * later) * h * h, np.sum(RADII * delta) * h)


def motion_reach(radii_at, delta, distance):
    """The largest h with motion_bound <= distance (bisection on the test's own bound)."""
    lo, hi = 0.0, 1.0
    if motion_bound(radii_at, delta, hi) <= distance:
        return np.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if motion_bound(radii_at, delta, mid) <= distance else (lo, mid)
    return lo


def test_sweep_spheres_bound_the_exact_axis_distances(world):
    """SweepModel.axis_radii is never below the exact largest distance of the robot's collision geometry
    (and a carried cup) from each joint axis, over random configurations; and the exact distances stay
    within the planner's global radii."""
    rng = np.random.default_rng(5)
    qs = rng.uniform(LOWER, UPPER, size=(150, 7))
    w = planning._world(world)
    for attached in (None, {"entity": "cup", "hand_from_object": [0.0, 0.0, 0.16, 0.7071068, 0.7071068, 0.0, 0.0]}):
        reset(world, attached=attached, fingers=0.035)
        points = None
        if attached is not None:
            from pydrake.geometry import Convex, Mesh

            inspector = w.checker.model().scene_graph().model_inspector()
            body = w.plant.GetBodyByName("cup", w.instances["cup"])
            X_HO = planning._pose7(attached["hand_from_object"])
            pts = []
            for g in w.plant.GetCollisionGeometriesForBody(body):
                shape, X = inspector.GetShape(g), X_HO @ inspector.GetPoseInFrame(g)
                assert isinstance(shape, (Convex, Mesh))
                h = shape.GetConvexHull()
                v = np.array([h.vertex(i) for i in range(h.num_vertices())])
                pts.append(v @ X.rotation().matrix().T + X.translation())
            points = np.concatenate(pts)
        exact = ExactRadii(world, points)
        slack = []
        for q, bound in zip(qs, w.sweep.axis_radii(qs, 0.035, w.attached_spheres)):
            e = exact(q)
            assert np.all(bound >= e - 1e-9), (q, bound, e)
            assert np.all(e <= RADII), (q, e)
            slack.append(bound - e)
        # Tight enough to be worth it: within 5 cm of the exact distances on average.
        assert np.mean(slack) < 0.05
    reset(world)


def test_sweep_bounds_hold_along_long_legs(world):
    """SweepBound (with SweepModel's radii at the leg's ends) is never below the largest displacement of
    any collision-geometry vertex over a part of the leg, sampled finely, from its start, its middle and
    its end, for legs from folded to stretched arms (where the axis distances change along the leg)."""
    reset(world)
    w = planning._world(world)
    exact = ExactRadii(world)
    rng = np.random.default_rng(6)
    folded = np.array([0.0, -1.2, 0.0, -2.9, 0.0, 1.8, 0.8])
    stretched = np.array([0.0, 1.2, 0.0, -0.2, 0.0, 1.0, 0.8])
    worst = 0.0
    for _ in range(12):
        a = np.clip(folded + rng.uniform(-0.3, 0.3, 7), LOWER, UPPER)
        b = np.clip(stretched + rng.uniform(-0.3, 0.3, 7) + np.array([2.0, 0, 0, 0, 0, 0, 0]) * rng.uniform(-1, 1), LOWER, UPPER)
        r_a, r_b = w.sweep.axis_radii(np.stack([a, b]), 0.04, None)
        bound = planning.SweepBound(np.abs(b - a), RADII, r_a, r_b)
        ts = np.linspace(0.0, 1.0, 401)
        positions = []
        for t in ts:
            full = planning._full(w, np.asarray([a + t * (b - a)]))[0]
            exact.plant.SetPositions(exact.ctx, full)
            pts = []
            for name, p in exact.points.items():
                X = exact.plant.EvalBodyPoseInWorld(exact.ctx, exact.plant.GetBodyByName(name, w.robot))
                pts.append(p @ X.rotation().matrix().T + X.translation())
            positions.append(np.concatenate(pts))
        positions = np.asarray(positions)
        for start, direction in ((0, 1), (200, 1), (200, -1), (400, -1)):
            a_at = bound.linear(ts[start])
            for k in (25, 50, 100, 200, 400):
                end = start + direction * k
                if not 0 <= end <= 400:
                    continue
                part = positions[min(start, end) : max(start, end) + 1]
                moved = float(np.max(np.linalg.norm(part - positions[start], axis=2)))
                allowed = bound.sweep(a_at, k / 400)
                assert moved <= allowed + 1e-9, (start, direction, k, moved, allowed)
                worst = max(worst, moved / allowed)
    # The bound is not vacuous.
    assert worst > 0.3
    reset(world)


def test_free_edges_keep_the_dense_step_between_evaluated_configurations(world):
    """On every edge reported free, consecutive evaluated configurations are at most STEP of robot motion
    apart (by exact axis distances at either one) unless their clearance balls cover the gap."""
    reset(world)
    w = planning._world(world)
    checker = w.checker
    exact = ExactRadii(world)
    rng = np.random.default_rng(0)
    # Short edges from configurations within 3 mm of an obstacle, where dense steps are needed.
    a = tight_configurations(world, rng, 60, within=0.003)
    b = np.clip(a + rng.uniform(-0.06, 0.06, size=a.shape), LOWER, UPPER)
    checked, dense = 0, 0
    try:
        for qa, qb in zip(a, b):
            w.checker = rec = Recorder(checker, w.arm_index)
            w.clearances = {}
            free, evaluations, _, _ = planning.path_clear(world, np.stack([qa, qb]), STEP, RADII)
            assert evaluations == len(rec.queries)
            if not free:
                continue
            checked += 1
            delta = np.abs(qb - qa)
            # Every query lies on the edge: its parameter t.
            along = []
            for q, d in rec.queries:
                t = float(np.dot(q - qa, qb - qa) / np.dot(qb - qa, qb - qa))
                assert np.allclose(q, qa + t * (qb - qa), atol=1e-9)
                along.append((t, d, exact(q)))
            along.sort(key=lambda x: x[0])
            assert along[0][0] == pytest.approx(0.0, abs=1e-12)
            assert along[-1][0] == pytest.approx(1.0, abs=1e-9)
            for (t0, d0, r0), (t1, d1, r1) in zip(along, along[1:]):
                assert d0 > 0 and d1 > 0
                h = t1 - t0
                step = min(motion_bound(r0, delta, h), motion_bound(r1, delta, h))
                covered = h < motion_reach(r0, delta, d0) + motion_reach(r1, delta, d1)
                assert step <= STEP + 1e-9 or covered, (t0, d0, t1, d1, step)
                dense += not covered
    finally:
        w.checker = checker
    assert checked >= 10, "too few free edges to test"
    assert dense >= 20, "too few dense steps to test"


def test_path_checks_find_what_fine_dense_checks_find(world):
    """Random edges around the drawer and the cup: where a check every 2 mm finds a collision, the path
    check reports one too, and a reported colliding configuration really collides."""
    reset(world)
    rng = np.random.default_rng(1)
    a, _ = random_edges(rng, 60, near=NEAR_DRAWER, spread=0.7)
    b = np.clip(a + rng.uniform(-0.3, 0.3, size=a.shape), LOWER, UPPER)
    blocked = 0
    for qa, qb in zip(a, b):
        free, _, _, q = planning.path_clear(world, np.stack([qa, qb]), STEP, RADII)
        hit = dense_first_collision(world, qa, qb, 0.002)
        if hit is not None:
            blocked += 1
            assert not free, f"a collision at {hit} was missed"
        if not free:
            assert not planning.check(world, np.asarray([q]))[0]
    assert blocked >= 10, "too few blocked edges to test"


def test_multi_waypoint_paths_report_the_blocked_waypoint(world):
    reset(world)
    rng = np.random.default_rng(2)
    # Free configurations near home, then one into the table.
    qs = np.clip(HOME + rng.uniform(-0.05, 0.05, size=(4, 7)), LOWER, UPPER)
    assert planning.check(world, qs).all()
    free, evaluations, edge, q = planning.path_clear(world, qs, STEP, RADII)
    assert free and edge == -1 and q is None and evaluations >= 4
    down = HOME.copy()
    down[1], down[3] = 1.5, -0.3  # the arm stretched forward and down through the table
    assert not planning.check(world, np.asarray([down]))[0]
    path = np.vstack([qs, down])
    free, _, edge, q = planning.path_clear(world, path, STEP, RADII)
    assert not free and edge == 3 and np.allclose(q, down)


def test_densely_sampled_paths_cost_one_query_per_clearance_ball(world):
    """Curved paths sampled every few millimetres, as timed trajectories and Cartesian lines are: a free
    one is checked with far fewer queries than it has waypoints, and where a check of every leg every 2 mm
    finds a collision, the path check reports one too, at a configuration that really collides."""
    reset(world)
    rng = np.random.default_rng(6)
    a, b = random_edges(rng, 40, near=NEAR_DRAWER, spread=0.6)
    bend = rng.uniform(-0.3, 0.3, size=a.shape)
    t = np.linspace(0.0, 1.0, 150)[:, None]
    free_paths, blocked, waypoints, queries = 0, 0, 0, 0
    for qa, qb, c in zip(a, b, bend):
        path = np.clip(qa + (qb - qa) * t + c * np.sin(np.pi * t), LOWER, UPPER)
        planning._world(world).clearances = {}
        free, evaluations, edge, q = planning.path_clear(world, path, STEP, RADII)
        hit = next(
            (k for k in range(len(path) - 1) if dense_first_collision(world, path[k], path[k + 1], 0.002) is not None),
            None,
        )
        if hit is not None:
            blocked += 1
            assert not free, f"a collision on leg {hit} was missed"
        if free:
            free_paths += 1
            waypoints += len(path)
            queries += evaluations
        else:
            assert 0 <= edge < len(path) - 1
            assert not planning.check(world, np.asarray([q]))[0]
    assert free_paths >= 5 and blocked >= 5, (free_paths, blocked)
    assert queries < 0.5 * waypoints, f"{queries} queries for {waypoints} waypoints"


def test_clearances_are_cached_per_state_only(world):
    """A configuration that collides with the open drawer is free once the drawer is closed: a state
    change must not reuse clearances of the previous state."""
    reset(world)
    w = planning._world(world)
    rng = np.random.default_rng(3)
    near = np.array([0.0, 0.5, 0.0, -1.8, 0.0, 2.3, 0.785])
    found = None
    for q in np.clip(near + rng.uniform(-0.6, 0.6, size=(400, 7)), LOWER, UPPER):
        pairs = planning.colliding({"world": world, "q": q.tolist()})["pairs"]
        if pairs and all(p[1] == "cabinet/drawer" for p in pairs):
            found = q
            break
    assert found is not None, "no configuration colliding with the drawer alone"
    free, _, _, _ = planning.path_clear(world, found[None, :], STEP, RADII)
    assert not free and w.clearances
    reset(world, joints={"cabinet/drawer_joint": 0.0})
    assert not w.clearances
    closed_free = bool(planning.check(world, found[None, :])[0])
    free, evaluations, _, _ = planning.path_clear(world, found[None, :], STEP, RADII)
    assert free == closed_free and evaluations == 1
    # The same query again is answered from the cache.
    assert planning.path_clear(world, found[None, :], STEP, RADII)[1] == 0
    reset(world)


def test_environment_pair_filters_change_no_robot_result():
    """The world built with SceneGraph's environment pairs filtered gives the same checks and clearances
    as one without, over random configurations, with and without a carried cup."""
    spec = scene.scene_spec(SCENE)
    layout = scene.nominal_layout(spec)
    ids = []
    for exclude in (True, False):
        wid = planning._build_world(spec, 0.01, exclude_environment=exclude)
        planning._set_layout(planning._world(wid), spec, layout)
        ids.append(wid)
    rng = np.random.default_rng(4)
    qs = np.clip(HOME + rng.uniform(-1.2, 1.2, size=(150, 7)), LOWER, UPPER)
    grasp = [0.0, 0.0, 0.16, 0.7071068, 0.7071068, 0.0, 0.0]
    for attached in (None, {"entity": "cup", "hand_from_object": grasp}):
        results = []
        for wid in ids:
            planning.set_state({"world": wid, "attached": attached, "fingers": 0.03})
            w = planning._world(wid)
            free = planning.check(wid, qs)
            d = []
            for q in planning._full(w, qs):
                c = w.checker.CalcRobotClearance(q, 0.04)
                d.append(float(np.min(c.distances())) if c.size() else 0.04)
            results.append((free, np.asarray(d)))
        assert np.array_equal(results[0][0], results[1][0])
        assert np.allclose(results[0][1], results[1][1], atol=1e-9)
        assert 0 < results[0][0].sum() < len(qs)
    for wid in ids:
        planning.close_world({"world": wid})


def test_padding_keeps_a_margin_and_zero_checks_the_exact_geometry(world):
    """``set_state``'s padding: configurations closer to the environment than it are blocked, clearances
    shrink by it, resting contacts (``touching``) keep their own allowance under it, and padding 0 gives
    back the exact geometry's results; values outside [0, MAX_PADDING_M] are refused."""
    rng = np.random.default_rng(5)
    tight = tight_configurations(world, rng, 12, within=0.004)
    w = planning._world(world)

    def clearances(qs):
        out = []
        for full in planning._full(w, qs):
            c = w.checker.CalcRobotClearance(full, 0.04)
            out.append(float(np.min(c.distances())) if c.size() else 0.04)
        return np.asarray(out)

    reset(world)
    exact = clearances(tight)
    assert np.all(planning.check(world, tight)) and np.all((exact > 0) & (exact < 0.004))
    reset(world, padding=0.005)
    assert not np.any(planning.check(world, tight))
    assert np.allclose(clearances(tight), exact - 0.005, atol=1e-9)
    # A path through them is blocked too (the clearance cache belongs to the state).
    assert not planning.path_clear(world, tight[:1], STEP, RADII)[0]
    reset(world, padding=0.0)
    assert np.all(planning.check(world, tight))
    assert np.allclose(clearances(tight), exact, atol=1e-9)
    # A support the hand touches keeps -TOUCH_M, whatever the padding.
    hand = w.plant.GetBodyByName("panda_hand", w.robot)
    table = planning._bodies(w, ["table"])[0]
    reset(world, padding=0.003, touching=["table"])
    assert w.checker.GetPaddingBetween(hand, table) == -planning.TOUCH_M
    link7 = w.plant.GetBodyByName("panda_link7", w.robot)
    assert w.checker.GetPaddingBetween(link7, table) == 0.003
    reset(world, padding=0.003)
    assert w.checker.GetPaddingBetween(hand, table) == 0.003
    for bad in (-0.001, float("nan"), 1.0):
        with pytest.raises(ValueError, match="padding"):
            reset(world, padding=bad)
    reset(world)
