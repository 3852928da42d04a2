"""The bridge's own surface: prepared models, kinematics, collision."""

import json

import numpy as np
import pytest

from knowdemo_bridge import collision, kinematics, paths, prepare
from knowdemo_bridge.robot import panda

HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def test_prepared_model_is_up_to_date_and_drake_ready():
    assert prepare.up_to_date()
    urdf = paths.panda_urdf().read_text()
    assert ".stl" not in urdf and ".dae" not in urdf
    assert urdf.count("<transmission") == 9
    pairs = json.loads((paths.panda_dir() / "disabled_pairs.json").read_text())
    assert len(pairs) > 20
    # A second run is a no-op.
    assert prepare.prepare()["status"] == "up to date"


def test_srdf_pairs_leave_44_self_pairs():
    assert panda().self_pairs == 44


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    q = HOME + rng.normal(0, 0.2, 7)
    J = kinematics.jacobian("panda_hand_tcp", q[None])[0]
    eps = 1e-6
    base = kinematics.fk(["panda_hand_tcp"], q[None])[0, 0]
    for i in range(7):
        dq = q.copy()
        dq[i] += eps
        moved = kinematics.fk(["panda_hand_tcp"], dq[None])[0, 0]
        v = (moved[:3, 3] - base[:3, 3]) / eps
        assert np.allclose(J[:3, i], v, atol=1e-5)


def test_ik_reports_unreachable_targets_as_unsolved():
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    q, solved, err = kinematics.ik("panda_hand_tcp", far[None], HOME[None], max_iters=50)
    assert not solved[0] and err[0] > 1.0
    assert np.all(q[0] >= panda().lower - 1e-12) and np.all(q[0] <= panda().upper + 1e-12)


def test_ik_sequence_stops_at_the_first_unsolved_target():
    home_tcp = kinematics.fk(["panda_hand_tcp"], HOME[None])[0, 0]
    near = home_tcp.copy()
    near[0, 3] += 0.01
    far = home_tcp.copy()
    far[:3, 3] = [3.0, 0.0, 0.5]
    targets = np.stack([near, far, home_tcp])
    q, solved, err = kinematics.ik_sequence("panda_hand_tcp", targets, HOME, max_iters=50)
    assert solved.tolist() == [True, False, False]
    assert np.isfinite(err[1]) and err[2] == np.inf
    # The target after the break is not attempted: it keeps the last attempted configuration.
    assert np.array_equal(q[2], q[1])


def test_bad_shapes_raise_value_errors():
    with pytest.raises(ValueError):
        kinematics.fk(["panda_hand"], np.zeros((2, 5)))
    with pytest.raises(ValueError):
        collision.set_world({"objects": [{"kind": "cone"}]})


def test_world_mesh_keeps_cavities(tmp_path):
    # An open box (five faces) around the hand: the hand inside the cavity does not touch the walls,
    # which a convex hull would fill.
    import trimesh

    hand = kinematics.fk(["panda_hand"], HOME[None])[0, 0][:3, 3]
    walls = []
    for size, offset in [
        ([0.3, 0.3, 0.02], [0, 0, -0.15]),
        ([0.02, 0.3, 0.3], [0.15, 0, 0]),
        ([0.02, 0.3, 0.3], [-0.15, 0, 0]),
        ([0.3, 0.02, 0.3], [0, 0.15, 0]),
        ([0.3, 0.02, 0.3], [0, -0.15, 0]),
    ]:
        w = trimesh.creation.box(size)
        w.apply_translation(offset)
        walls.append(w)
    cup = trimesh.util.concatenate(walls)
    path = tmp_path / "cavity.obj"
    cup.export(path)
    collision.set_world({"objects": [{"name": "cavity", "kind": "mesh", "path": str(path),
                                      "pose": [hand[0], hand[1], hand[2] - 0.1, 1, 0, 0, 0]}]})
    assert not collision.check(HOME[None])[0]
    # The same mesh's convex hull swallows the hand.
    hull = tmp_path / "hull.obj"
    cup.convex_hull.export(hull)
    collision.set_world({"objects": [{"name": "hull", "kind": "mesh", "path": str(hull),
                                      "pose": [hand[0], hand[1], hand[2] - 0.1, 1, 0, 0, 0]}]})
    assert collision.check(HOME[None])[0]
    collision.set_world({"objects": []})


def test_stalled_solves_stop_early_only_when_asked(monkeypatch):
    """An unreachable target: the full budget without ``stall``, a few iterations with it (counted as
    Jacobian passes); reachable targets from nearby seeds solve the same either way."""
    import pinocchio as pin

    passes = []
    real = pin.computeJointJacobians
    monkeypatch.setattr(pin, "computeJointJacobians", lambda *a: (passes.append(1), real(*a))[1])
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    for stall, expected in ((False, 200), (True, None)):
        passes.clear()
        _, solved, _ = kinematics.ik("panda_hand_tcp", far[None], HOME[None], stall=stall)
        assert not solved[0]
        if expected is None:
            assert len(passes) < 40
        else:
            assert len(passes) == expected
    rng = np.random.default_rng(1)
    qs = HOME + rng.normal(0, 0.3, size=(20, 7))
    targets = kinematics.fk(["panda_hand_tcp"], qs)[:, 0]
    seeds = qs + rng.normal(0, 0.1, size=qs.shape)
    a = kinematics.ik("panda_hand_tcp", targets, seeds)
    b = kinematics.ik("panda_hand_tcp", targets, seeds, stall=True)
    assert a[1].sum() >= 15
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[0][a[1]], b[0][b[1]])


def test_decimated_visuals_keep_their_surface_and_one_part_per_material():
    # Decimated as triangle soups, the parts kept ~11% of their surface and the Panda rendered as scattered
    # fragments in every image.
    import trimesh

    src = paths.erd_panda_dir() / "meshes" / "visual"
    for gltf in sorted((paths.panda_dir() / "meshes" / "visual").glob("*.gltf")):
        dae = trimesh.load(src / f"{gltf.stem}.dae", force="scene")
        prepared = trimesh.load(gltf, force="scene")
        assert abs(prepared.area - dae.area) < 0.1 * dae.area, gltf.name  # 0.95-1.08 here
        doc = json.loads(gltf.read_text())
        primitives = [p for m in doc["meshes"] for p in m["primitives"]]
        assert all("NORMAL" in p["attributes"] for p in primitives), gltf.name
        materials = [p.get("material") for p in primitives]
        assert len(materials) == len(set(materials)), gltf.name
    faces = sum(len(m.faces) for m in [trimesh.load(g, force="mesh") for g in (paths.panda_dir() / "meshes" / "visual").glob("*.gltf")])
    assert faces < 134_000 / 8
