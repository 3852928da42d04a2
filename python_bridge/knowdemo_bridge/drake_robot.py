"""The prepared Panda in Drake's MultibodyPlant: loading, the SRDF's collision filters, and kinematics
for the Pinocchio/Drake agreement check."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import paths
from .robot import ARM_JOINTS, FINGER_JOINTS, panda



def add_panda(plant, parser=None, urdf=None, base_link: str = "panda_link0"):
    """Adds the prepared Panda (or ``urdf``) to ``plant`` with ``base_link`` welded at the world origin;
    returns the model instance. Apply the SRDF's pairs with :func:`apply_disabled_pairs`."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser

    urdf = paths.require(Path(urdf) if urdf else paths.panda_urdf(), "the prepared Panda URDF")
    parser = parser or Parser(plant)
    (instance,) = parser.AddModels(str(urdf))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base_link, instance), RigidTransform())
    return instance


def apply_disabled_pairs(plant, scene_graph, instance, pairs_file=None) -> int:
    """Excludes collisions between the SRDF's disabled link pairs (``pairs_file``, default the prepared
    Panda's); returns how many pairs were applied."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    pairs_file = Path(pairs_file) if pairs_file else paths.panda_dir() / "disabled_pairs.json"
    pairs = json.loads(paths.require(pairs_file, "SRDF pairs").read_text())
    manager = scene_graph.collision_filter_manager()
    applied = 0
    for a, b in pairs:
        ga = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(a, instance))
        gb = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(b, instance))
        if ga and gb:
            manager.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(ga), GeometrySet(gb)))
            applied += 1
    return applied


class DrakePanda:
    """A kinematics-only plant of the Panda (no SceneGraph), for comparisons with Pinocchio."""

    def __init__(self) -> None:
        from pydrake.multibody.plant import MultibodyPlant

        self.plant = MultibodyPlant(time_step=0.0)
        self.instance = add_panda(self.plant)
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        # Map Pinocchio's joint order to Drake's position indices.
        names = ARM_JOINTS + FINGER_JOINTS
        self.index = [self.plant.GetJointByName(n, self.instance).position_start() for n in names]
        self.actuators = self.plant.num_actuators()

    def fk(self, frames: list[str], q: np.ndarray) -> np.ndarray:
        """``(N, F, 4, 4)`` world-from-frame poses (q in Pinocchio's joint order)."""
        q = panda().full_q(q)
        out = np.empty((q.shape[0], len(frames), 4, 4))
        drake_frames = [self.plant.GetFrameByName(f, self.instance) for f in frames]
        positions = np.zeros(self.plant.num_positions())
        for n in range(q.shape[0]):
            positions[self.index] = q[n]
            self.plant.SetPositions(self.context, positions)
            for k, frame in enumerate(drake_frames):
                out[n, k] = frame.CalcPoseInWorld(self.context).GetAsMatrix4()
        return out


@lru_cache(maxsize=1)
def drake_panda() -> DrakePanda:
    return DrakePanda()


AGREEMENT_FRAMES = ["panda_link1", "panda_link4", "panda_link7", "panda_hand", "panda_hand_tcp", "panda_leftfinger"]


def agreement(request: dict) -> dict:
    """Pinocchio vs Drake forward kinematics on ``n`` random configurations within limits (``seed``).

    Returns the worst translation difference (m) and rotation difference (Frobenius norm) over the frames.
    """
    from .kinematics import fk

    n = int(request.get("n", 100))
    rng = np.random.default_rng(int(request.get("seed", 0)))
    robot = panda()
    q = rng.uniform(robot.lower, robot.upper, size=(n, robot.nq))
    a = fk(AGREEMENT_FRAMES, q)
    b = drake_panda().fk(AGREEMENT_FRAMES, q)
    dt = float(np.abs(a[..., :3, 3] - b[..., :3, 3]).max())
    dr = float(np.linalg.norm(a[..., :3, :3] - b[..., :3, :3], axis=(-2, -1)).max())
    return {
        "configurations": n,
        "frames": AGREEMENT_FRAMES,
        "max_translation_m": dt,
        "max_rotation": dr,
        "drake_actuators": drake_panda().actuators,
    }
