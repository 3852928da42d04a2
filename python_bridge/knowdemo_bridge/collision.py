"""Self and world collision of the Panda with Pinocchio + coal, batched over configurations.

The world is a list of boxes and triangle meshes fixed in the robot-base frame, set with
:func:`set_world`. Meshes are kept as BVHs (not convex hulls), so cavities stay open. Self-collision
uses every pair of the Panda's collision geometries except the SRDF's disabled pairs.
"""

from __future__ import annotations

import numpy as np

from .robot import panda


def _pose_to_se3(pose):
    import pinocchio as pin

    p = np.asarray(pose, dtype=np.float64)
    if p.shape == (4, 4):
        return pin.SE3(p[:3, :3], p[:3, 3])
    if p.shape == (7,):
        # x y z qw qx qy qz
        quat = pin.Quaternion(p[3], p[4], p[5], p[6])
        quat.normalize()
        return pin.SE3(quat.matrix(), p[:3])
    raise ValueError(f"a pose is a 4x4 matrix or [x, y, z, qw, qx, qy, qz], got shape {p.shape}")


class World:
    """The robot's geometry plus fixed world objects, with the collision pairs to check."""

    def __init__(self, objects: list[dict]):
        import coal
        import pinocchio as pin

        robot = panda()
        self.robot = robot
        self.geom_model = robot.geom_model.copy()
        self.names: list[str] = []
        loader = coal.MeshLoader()
        for k, obj in enumerate(objects):
            name = str(obj.get("name", f"object_{k}"))
            kind = obj.get("kind")
            placement = _pose_to_se3(obj.get("pose", np.eye(4)))
            if kind == "box":
                size = np.asarray(obj["size"], dtype=np.float64)
                if size.shape != (3,) or np.any(size <= 0):
                    raise ValueError(f"world object {name!r}: box size must be three positive lengths")
                shape = coal.Box(*size)
            elif kind == "sphere":
                shape = coal.Sphere(float(obj["radius"]))
            elif kind == "mesh":
                scale = np.asarray(obj.get("scale", [1.0, 1.0, 1.0]), dtype=np.float64)
                shape = loader.load(str(obj["path"]), scale)
            else:
                raise ValueError(f"world object {name!r}: unknown kind {kind!r} (box, sphere or mesh)")
            geom = pin.GeometryObject(f"world/{name}", 0, 0, placement, shape)
            gid = self.geom_model.addGeometryObject(geom)
            self.names.append(name)
            for rid in range(robot.robot_geoms):
                # The base link never moves relative to the world: skip its pairs.
                if self.geom_model.geometryObjects[rid].parentJoint == 0:
                    continue
                self.geom_model.addCollisionPair(pin.CollisionPair(rid, gid))
        self.geom_data = self.geom_model.createData()
        self.pair_names = []
        for cp in self.geom_model.collisionPairs:
            a = self.geom_model.geometryObjects[cp.first].name
            b = self.geom_model.geometryObjects[cp.second].name
            self.pair_names.append((a, b))

    def check(self, q: np.ndarray, stop_at_first: bool = True) -> np.ndarray:
        """``(N,)`` bool: True where the configuration is in collision (self or world)."""
        import pinocchio as pin

        q = self.robot.full_q(q)
        out = np.empty(q.shape[0], dtype=bool)
        model, data = self.robot.model, self.robot.data
        for n in range(q.shape[0]):
            out[n] = pin.computeCollisions(model, data, self.geom_model, self.geom_data, q[n], stop_at_first)
        return out

    def colliding_pairs(self, q: np.ndarray) -> list[list[tuple[str, str]]]:
        """Per configuration, the names of every colliding pair (for diagnostics)."""
        import pinocchio as pin

        q = self.robot.full_q(q)
        result = []
        for n in range(q.shape[0]):
            pin.computeCollisions(self.robot.model, self.robot.data, self.geom_model, self.geom_data, q[n], False)
            hits = [
                self.pair_names[k]
                for k, r in enumerate(self.geom_data.collisionResults)
                if r.isCollision()
            ]
            result.append(hits)
        return result

    def min_distance(self, q: np.ndarray) -> np.ndarray:
        """``(N,)`` minimum distance (metres) over every checked pair; <= 0 means contact or penetration."""
        import pinocchio as pin

        q = self.robot.full_q(q)
        out = np.empty(q.shape[0])
        model, data = self.robot.model, self.robot.data
        for n in range(q.shape[0]):
            pin.computeDistances(model, data, self.geom_model, self.geom_data, q[n])
            out[n] = min(r.min_distance for r in self.geom_data.distanceResults)
        return out


_WORLD: World | None = None


def set_world(request: dict) -> dict:
    """Replaces the collision world. ``request = {"objects": [{"name", "kind": "box"|"sphere"|"mesh",
    "size" | "radius" | "path" (+ "scale"), "pose": 4x4 or [x, y, z, qw, qx, qy, qz]}]}``."""
    global _WORLD
    _WORLD = World(list(request.get("objects", [])))
    return {"objects": len(_WORLD.names), "pairs": len(_WORLD.pair_names)}


def world() -> World:
    """The current world (the robot alone until :func:`set_world` is called)."""
    global _WORLD
    if _WORLD is None:
        _WORLD = World([])
    return _WORLD


def check(q: np.ndarray) -> np.ndarray:
    return world().check(q)


def min_distance(q: np.ndarray) -> np.ndarray:
    return world().min_distance(q)
