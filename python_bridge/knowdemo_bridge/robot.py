"""The prepared Franka Panda in Pinocchio (kinematics) and coal (collision).

Configurations are ``(N, 9)`` float64 arrays in Pinocchio's joint order: ``panda_joint1..7`` then the two
finger joints (each finger's opening in metres, from 0 to the URDF's upper limit). ``(N, 7)`` arrays are
accepted everywhere and get the fingers fully open (at that upper limit).
"""

from __future__ import annotations

import json
from functools import lru_cache

import numpy as np

from . import paths

ARM_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FINGER_JOINTS = ["panda_finger_joint1", "panda_finger_joint2"]
TCP_FRAME = "panda_hand_tcp"


class Panda:
    """Pinocchio model + collision geometry of the prepared Panda, shared by every call."""

    def __init__(self) -> None:
        import pinocchio as pin

        urdf = paths.require(paths.panda_urdf(), "the prepared Panda URDF")
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.data = self.model.createData()
        self.geom_model = pin.buildGeomFromUrdf(self.model, str(urdf), pin.GeometryType.COLLISION)
        self.robot_geoms = self.geom_model.ngeoms
        self.geom_model.addAllCollisionPairs()
        pairs_file = paths.require(paths.panda_dir() / "disabled_pairs.json", "the Panda's SRDF pairs")
        self.disabled_pairs = [tuple(p) for p in json.loads(pairs_file.read_text())]
        self._remove_disabled_pairs()
        self.self_pairs = len(self.geom_model.collisionPairs)
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.nq = self.model.nq

    def _remove_disabled_pairs(self) -> None:
        import pinocchio as pin

        disabled = {frozenset(p) for p in self.disabled_pairs}
        keep = []
        for cp in self.geom_model.collisionPairs:
            a = self.geom_model.geometryObjects[cp.first]
            b = self.geom_model.geometryObjects[cp.second]
            la = self.model.frames[a.parentFrame].name
            lb = self.model.frames[b.parentFrame].name
            if frozenset((la, lb)) not in disabled:
                keep.append((cp.first, cp.second))
        self.geom_model.removeAllCollisionPairs()
        for i, j in keep:
            self.geom_model.addCollisionPair(pin.CollisionPair(i, j))

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise ValueError(f"unknown frame {name!r} of the Panda")
        return self.model.getFrameId(name)

    def full_q(self, q: np.ndarray) -> np.ndarray:
        """``(N, 7)`` or ``(N, 9)`` -> ``(N, 9)``; raises ValueError on other shapes or non-finite values."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] not in (7, self.nq):
            raise ValueError(f"configurations must have shape (N, 7) or (N, {self.nq}), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("configurations contain NaN or infinite values")
        if q.shape[1] == 7:
            q = np.hstack([q, np.tile(self.upper[7:], (q.shape[0], 1))])
        return np.ascontiguousarray(q)


@lru_cache(maxsize=1)
def panda() -> Panda:
    """The process-wide Panda model (loaded once)."""
    return Panda()
