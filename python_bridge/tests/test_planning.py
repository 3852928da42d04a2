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

from knowdemo_bridge import planning, scene  # noqa: E402

SCENE = ROOT / "models" / "tasks" / "cup_to_cabinet" / "scene.json"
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
    out = planning.open_world({"scene": str(SCENE)})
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


def test_free_edges_keep_the_dense_step_between_evaluated_configurations(world):
    """On every edge reported free, consecutive evaluated configurations are at most STEP of sweep apart
    unless their clearance balls cover the gap between them."""
    reset(world)
    w = planning._world(world)
    checker = w.checker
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
            sweep = float(np.sum(RADII * np.abs(qb - qa)))
            # Every query lies on the edge: its position s along the sweep.
            along = []
            for q, d in rec.queries:
                t = float(np.dot(q - qa, qb - qa) / np.dot(qb - qa, qb - qa))
                assert np.allclose(q, qa + t * (qb - qa), atol=1e-9)
                along.append((t * sweep, d))
            along.sort()
            assert along[0][0] == pytest.approx(0.0, abs=1e-12)
            assert along[-1][0] == pytest.approx(sweep, abs=1e-9)
            for (s0, d0), (s1, d1) in zip(along, along[1:]):
                assert d0 > 0 and d1 > 0
                assert s1 - s0 <= STEP + 1e-12 or s1 - s0 < d0 + d1, (s0, d0, s1, d1)
                dense += s1 - s0 >= d0 + d1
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
    spec = scene.load_scene(SCENE)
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
