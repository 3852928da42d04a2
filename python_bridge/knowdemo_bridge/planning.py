"""The planning world: Drake's SceneGraphCollisionChecker over the Panda and a scene's entities (the scene as
Rust resolved it: ``knowdemo_bridge.scene.scene_spec``).

A world is the robot welded at the origin plus every present entity of a layout (fixed ones welded, movable
ones free bodies, articulated joints from their URDFs). Configurations crossing from Rust are the 7 arm
joints; the checker's full configuration adds the fingers, every articulated joint and every free body's
pose, filled from the world's current *state*:

- ``joints``: articulated joint positions by ``"entity/joint"`` (the drawer while it is pushed),
- ``fingers``: the finger opening (m per finger),
- ``attached``: an entity carried by the hand: its collision geometry moves with ``panda_hand`` at a fixed
  ``hand_from_object`` and the entity's own free body is parked far away, so the carried object is checked
  against the environment but not against the fingers holding it,
- ``allowed``: entities (or ``entity/link``) the gripper may touch in this segment (the drawer handle while
  it is grasped, the door panel while it is pushed),
- ``touching``: entities the hand and what it carries may touch up to ``TOUCH_M`` deep (a carried object
  resting on its support at the start of a lift and the end of a placement),
- ``padding``: how far (m) every robot body (and the carried object) must stay from the environment. The
  planner keeps a margin of at least half its check step, so that a link cannot touch a surface between
  two checked configurations; the timed trajectory is checked again with 0 (the exact geometry).

Only pairs with a robot body (or the carried object) are checked: objects resting on each other are not
collisions (SceneGraph filters environment pairs altogether, so its queries do not compute them either). Infeasible is a result: checks return booleans.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .robot import ARM_JOINTS

FINGER_JOINTS = ["panda_finger_joint1", "panda_finger_joint2"]
GRIPPER_BODIES = ["panda_hand", "panda_leftfinger", "panda_rightfinger"]
PARK_Z = -50.0
#: How deep (m) a carried object may touch its support while leaving or reaching it.
TOUCH_M = 0.005
#: The largest environment padding ``set_state`` accepts (m).
MAX_PADDING_M = 0.05


@dataclass
class World:
    diagram: object
    plant: object
    checker: object
    robot: object
    instances: dict
    roots: dict
    layout: dict
    base_q: np.ndarray
    arm_index: list
    finger_index: list
    joint_index: dict
    free_index: dict  # entity id -> position start of its free body (qw qx qy qz x y z)
    state: dict = field(default_factory=dict)
    attached_ids: list = field(default_factory=list)
    filtered: list = field(default_factory=list)
    padded: list = field(default_factory=list)
    #: The padding (m) of every robot-environment pair under the current state (``set_state``'s
    #: ``padding``): a margin kept from the environment while planning, 0 to check the exact geometry.
    padding: float = 0.0
    attached_key: tuple | None = None
    #: Robot clearance (m) by arm configuration (its bytes) and influence distance, under the current
    #: state (emptied by every state change): RRT tree nodes and path waypoints are the ends of many
    #: checked edges.
    clearances: dict = field(default_factory=dict)
    #: Spheres enclosing each moving robot body's collision geometry (see :class:`SweepModel`).
    sweep: "SweepModel | None" = None
    #: Spheres enclosing the carried object, in the hand frame: ``(centres (k, 3), radii (k,))``.
    attached_spheres: tuple | None = None


_WORLDS: dict[int, World] = {}
_NEXT_ID = [1]


def _matrix(values):
    from pydrake.math import RigidTransform, RotationMatrix

    m = np.asarray(values, dtype=float).reshape(4, 4)
    u, _, vt = np.linalg.svd(m[:3, :3])
    return RigidTransform(RotationMatrix(u @ vt), m[:3, 3])


def _pose7(values):
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RigidTransform

    p = np.asarray(values, dtype=float)
    q = Quaternion(p[3:7] / np.linalg.norm(p[3:7]))
    return RigidTransform(q, p[:3])


def open_world(request: dict) -> dict:
    """Builds (or reuses, by scene file) the planning world of ``request["scene"]`` (Rust's resolved scene)
    and sets ``request["layout"]`` (the Rust ``Layout`` JSON; the scene's nominal state when absent). Every entity is a floating body in the
    planning plant, so a new layout only changes positions, never the plant; entities absent from the
    layout are parked far below the world. Returns ``{"world": id, "positions": n, "entities": [...],
    "joints": [...]}``."""
    from . import scene as scene_mod

    spec = scene_mod.scene_spec(request["scene"])
    key = (spec.file, float(request.get("edge_step", 0.01)))
    wid = _BY_SCENE.get(key)
    if wid is None:
        wid = _build_world(spec, key[1])
        _BY_SCENE[key] = wid
    world = _WORLDS[wid]
    layout = request.get("layout") or scene_mod.nominal_layout(spec)
    _set_layout(world, spec, layout)
    return {
        "world": wid,
        "positions": int(world.plant.num_positions()),
        "entities": sorted(world.instances),
        "joints": sorted(world.joint_index),
    }


_BY_SCENE: dict = {}


def _build_world(spec, edge_step: float, exclude_environment: bool = True) -> int:
    """Builds a planning world and registers it; ``exclude_environment=False`` keeps SceneGraph's
    environment-environment pairs (only to compare against: the checker's results are the same)."""
    from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

    from . import scene as scene_mod

    from .drake_robot import add_panda, apply_disabled_pairs

    builder = RobotDiagramBuilder(time_step=0.0)
    plant, scene_graph = builder.plant(), builder.scene_graph()
    parser = builder.parser()
    parser.SetAutoRenaming(True)
    instances, roots = {}, {}
    for e in spec.entities:
        (inst,) = parser.AddModels(str(e.urdf))
        plant.RenameModelInstance(inst, e.id)
        root = scene_mod.root_body(plant, inst)
        instances[e.id], roots[e.id] = inst, root
    robot = add_panda(plant, parser)
    apply_disabled_pairs(plant, scene_graph, robot)
    plant.Finalize()
    if exclude_environment:
        _exclude_environment_pairs(plant, scene_graph, instances)
    diagram = builder.Build()
    checker = SceneGraphCollisionChecker(
        model=diagram,
        robot_model_instances=[robot],
        edge_step_size=edge_step,
        env_collision_padding=0.0,
        self_collision_padding=0.0,
    )
    # The checker owns the diagram now: use its plant.
    plant = checker.plant()
    # The base link sits on the table and never moves: it is not checked against the environment.
    base = plant.GetBodyByName("panda_link0", robot)
    for inst in instances.values():
        for b in plant.GetBodyIndices(inst):
            checker.SetCollisionFilteredBetween(base, plant.get_body(b), True)
    arm_index = [plant.GetJointByName(n, robot).position_start() for n in ARM_JOINTS]
    finger_index = [plant.GetJointByName(n, robot).position_start() for n in FINGER_JOINTS]
    joint_index = {}
    for eid, inst in instances.items():
        for j in plant.GetJointIndices(inst):
            joint = plant.get_joint(j)
            if joint.num_positions() == 1:
                joint_index[f"{eid}/{joint.name()}"] = joint.position_start()
    free_index = {eid: plant.get_body(roots[eid].index()).floating_positions_start() for eid in instances}
    world = World(
        checker.model(), plant, checker, robot, instances, roots, {}, np.zeros(plant.num_positions()),
        arm_index, finger_index, joint_index, free_index,
    )
    world.sweep = SweepModel.of_robot(plant, checker.model().scene_graph().model_inspector(), robot)
    wid = _NEXT_ID[0]
    _NEXT_ID[0] += 1
    _WORLDS[wid] = world
    return wid


def _exclude_environment_pairs(plant, scene_graph, instances: dict) -> None:
    """Filters every pair of environment geometries in SceneGraph itself. The checker never reports them
    (only pairs with a robot body count), but SceneGraph's queries computed them all the same, at every
    check: objects resting on the table, the drawer in its cabinet and the absent entities parked on top
    of each other, several in contact, each query. Robot pairs are unchanged."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    ids = []
    for inst in instances.values():
        for b in plant.GetBodyIndices(inst):
            ids.extend(plant.GetCollisionGeometriesForBody(plant.get_body(b)))
    if ids:
        scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(ids)))


def _park(q: np.ndarray, start: int) -> None:
    q[start : start + 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, PARK_Z]


def _set_free(q: np.ndarray, start: int, X) -> None:
    quat = X.rotation().ToQuaternion()
    q[start : start + 4] = [quat.w(), quat.x(), quat.y(), quat.z()]
    q[start + 4 : start + 7] = X.translation()


def _set_layout(world: World, spec, layout: dict) -> None:
    q = np.zeros(world.plant.num_positions())
    poses = layout.get("world_from_entity", {})
    for eid, start in world.free_index.items():
        if eid in poses:
            _set_free(q, start, _matrix(poses[eid]))
        else:
            _park(q, start)
    for eid, joints in layout.get("joint_positions", {}).items():
        for name, value in joints.items():
            key = f"{eid}/{name}"
            if key not in world.joint_index:
                raise ValueError(f"layout joint {key!r} is not in the scene")
            q[world.joint_index[key]] = float(value)
    q[world.finger_index] = 0.04
    world.layout = layout
    world.base_q = q
    world.state = {"q": q.copy()}
    world.clearances = {}


def close_world(request: dict) -> dict:
    _WORLDS.pop(int(request["world"]), None)
    return {"open": len(_WORLDS)}


def _world(wid) -> World:
    try:
        return _WORLDS[int(wid)]
    except KeyError:
        raise ValueError(f"no planning world {wid}: open one with open_world") from None


def _bodies(world: World, names: list[str]):
    out = []
    for name in names:
        eid, _, link = name.partition("/")
        inst = world.instances.get(eid)
        if inst is None:
            raise ValueError(f"unknown entity {eid!r} in the planning world")
        if link:
            out.append(world.plant.GetBodyByName(link, inst))
        else:
            out.extend(world.plant.get_body(b) for b in world.plant.GetBodyIndices(inst))
    return out


def set_state(request: dict) -> dict:
    """Sets the world's segment state: ``{"world", "joints": {"entity/joint": q}, "fingers": m,
    "attached": {"entity": id, "hand_from_object": [x y z qw qx qy qz]} | null, "allowed": [names],
    "touching": [names], "padding": m}`` (see the module doc). Raises ValueError before changing anything
    when the padding is not within [0, MAX_PADDING_M]."""
    from pydrake.geometry import Box, Convex, Mesh  # noqa: F401 - shape types come from the inspector

    world = _world(request["world"])
    plant, checker = world.plant, world.checker
    padding = float(request.get("padding", 0.0))
    if not (np.isfinite(padding) and 0.0 <= padding <= MAX_PADDING_M):
        raise ValueError(f"padding must be within [0, {MAX_PADDING_M}] m, got {padding}")
    world.clearances = {}
    # Undo the previous segment's filters and attachments.
    for a, b in world.filtered:
        checker.SetCollisionFilteredBetween(a, b, False)
    world.filtered = []
    if padding != world.padding or world.padded:
        # Every robot-environment pair, the resting contacts of the previous state included.
        checker.SetPaddingAllRobotEnvironmentPairs(padding)
        world.padding = padding
    world.padded = []
    attached = request.get("attached")
    key = (attached["entity"], tuple(float(v) for v in attached["hand_from_object"])) if attached else None
    # Re-attaching the same object at the same grasp is skipped: adding and removing shapes is the
    # expensive part of a state change.
    keep = key is not None and key == world.attached_key
    if world.attached_ids and not keep:
        checker.RemoveAllAddedCollisionShapes()
        world.attached_ids = []
        world.attached_key = None
        world.attached_spheres = None
    q = world.base_q.copy()
    for name, value in request.get("joints", {}).items():
        if name not in world.joint_index:
            raise ValueError(f"unknown articulated joint {name!r} (known: {sorted(world.joint_index)})")
        q[world.joint_index[name]] = float(value)
    for eid, pose in request.get("poses", {}).items():
        if eid not in world.free_index:
            raise ValueError(f"unknown entity {eid!r} in poses")
        _set_free(q, world.free_index[eid], _pose7(pose))
    fingers = float(request.get("fingers", 0.04))
    q[world.finger_index] = fingers
    gripper = [plant.GetBodyByName(n, world.robot) for n in GRIPPER_BODIES]
    if attached and keep:
        _park(q, world.free_index[attached["entity"]])
    elif attached:
        eid = attached["entity"]
        if eid not in world.free_index:
            raise ValueError(f"only a free (movable) entity can be attached, not {eid!r}")
        hand = plant.GetBodyByName("panda_hand", world.robot)
        X_HO = _pose7(attached["hand_from_object"])
        inspector = world.checker.model().scene_graph().model_inspector()
        pieces = []
        for body in _bodies(world, [eid]):
            X_OB = plant.CalcRelativeTransform(plant.CreateDefaultContext(), world.roots[eid].body_frame(), body.body_frame())
            for gid in plant.GetCollisionGeometriesForBody(body):
                pieces.append((inspector.GetShape(gid), X_OB @ inspector.GetPoseInFrame(gid)))
        hull = _hull_of(pieces)
        world.attached_spheres = _enclosing_spheres(_shape_points(pieces, X_HO))
        if hull is not None:
            # One convex hull instead of the object's pieces: it encloses them (conservative: a carried
            # object only grows) and costs one shape per query instead of one per piece.
            checker.AddCollisionShapeToBody("attached", hand, hull, X_HO)
        else:
            for shape, X_OG in pieces:
                checker.AddCollisionShapeToBody("attached", hand, shape, X_HO @ X_OG)
        world.attached_ids.append(eid)
        world.attached_key = key
        # Park the real body far below the world so it collides with nothing.
        _park(q, world.free_index[eid])
    for name in request.get("allowed", []):
        for body in _bodies(world, [name]):
            for g in gripper:
                checker.SetCollisionFilteredBetween(g, body, True)
                world.filtered.append((g, body))
    # Resting contact: the hand (with what it carries) may touch these within TOUCH_M (a carried object
    # leaving or reaching its support), without filtering the pair altogether.
    hand_body = plant.GetBodyByName("panda_hand", world.robot)
    for name in request.get("touching", []):
        for body in _bodies(world, [name]):
            checker.SetPaddingBetween(hand_body, body, -TOUCH_M)
            world.padded.append((hand_body, body))
    world.state = {"q": q}
    return {"positions": int(q.shape[0]), "attached": world.attached_ids, "allowed": len(world.filtered)}


def _shape_points(pieces, X=None) -> np.ndarray:
    """Points ``(n, 3)`` whose convex hull encloses every shape of ``[(shape, X_OG)]``, in frame O (or in
    the frame ``X`` maps O into): hull vertices of meshes and convexes, box corners, a sphere's bounding
    cube, a cylinder's or capsule's bounding box."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, Sphere

    cube = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    out = []
    for shape, X_OG in pieces:
        if isinstance(shape, (Convex, Mesh)):
            h = shape.GetConvexHull()
            local = np.array([h.vertex(i) for i in range(h.num_vertices())])
        elif isinstance(shape, Box):
            local = cube * (np.array([shape.width(), shape.depth(), shape.height()]) / 2.0)
        elif isinstance(shape, Sphere):
            local = cube * shape.radius()
        elif isinstance(shape, Cylinder):
            local = cube * np.array([shape.radius(), shape.radius(), shape.length() / 2.0])
        elif isinstance(shape, Capsule):
            r = shape.radius()
            local = cube * np.array([r, r, shape.length() / 2.0 + r])
        else:
            raise ValueError(f"no enclosing points for a {type(shape).__name__} shape")
        X_G = X_OG if X is None else X @ X_OG
        out.append(local @ X_G.rotation().matrix().T + X_G.translation())
    return np.concatenate(out) if out else np.zeros((0, 3))


#: Spheres per body (or carried object) enclosing its collision geometry for the sweep bounds.
SPHERES_PER_BODY = 6


def _enclosing_spheres(points: np.ndarray, count: int = SPHERES_PER_BODY) -> tuple:
    """``(centres (k, 3), radii (k,))``: ``points`` split into ``count`` slabs along their principal
    axis, one sphere around each (centre the slab's centroid, radius its farthest point, plus 1 µm). Every
    point lies in a sphere, so a convex function's maximum over the points' hull (a distance from an
    axis) is at most its maximum over the spheres."""
    if points.shape[0] == 0:
        return np.zeros((0, 3)), np.zeros(0)
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    order = np.argsort(centred @ vt[0])
    centres, radii = [], []
    for chunk in np.array_split(order, min(count, points.shape[0])):
        p = points[chunk]
        c = p.mean(axis=0)
        centres.append(c)
        radii.append(float(np.max(np.linalg.norm(p - c, axis=1))) + 1e-6)
    return np.asarray(centres), np.asarray(radii)


@dataclass
class SweepModel:
    """How far a joint motion can move the robot at a configuration: spheres enclosing each moving body's
    collision geometry, expressed in the frame of the Pinocchio joint that carries the body (the arm
    joints 1-7, the hand on joint 7, each finger on its own joint), and the last arm joint each body
    follows. :meth:`axis_radii` gives, per arm joint, the largest distance of the bodies after it (and a
    carried object) from its axis."""

    joint_ids: np.ndarray  # (n,) per sphere, the Pinocchio joint carrying it
    centres: np.ndarray  # (n, 3), each in that joint's frame
    radii: np.ndarray  # (n,)
    joint_of: np.ndarray  # (n,) the index (0-6) of the last arm joint each sphere follows
    hand_in_joint7: np.ndarray  # (4, 4) panda_hand's frame in joint 7's

    @staticmethod
    def of_robot(plant, inspector, instance) -> "SweepModel":
        from .robot import panda

        robot = panda()
        model = robot.model
        for i in range(1, 8):
            if model.names[i] != f"panda_joint{i}":
                raise ValueError(f"Pinocchio's joint {i} is {model.names[i]!r}, not panda_joint{i}")
        joint_ids, centres, radii, joint_of = [], [], [], []
        for k, name in enumerate([f"panda_link{i}" for i in range(1, 8)] + GRIPPER_BODIES):
            body = plant.GetBodyByName(name, instance)
            pieces = [(inspector.GetShape(g), inspector.GetPoseInFrame(g)) for g in plant.GetCollisionGeometriesForBody(body)]
            frame = model.frames[robot.frame_id(name)]
            X = frame.placement.homogeneous  # the link's frame in its joint's
            c, r = _enclosing_spheres(_shape_points(pieces))
            centres.append(c @ X[:3, :3].T + X[:3, 3])
            radii.append(r)
            joint_ids += [frame.parentJoint] * len(r)
            joint_of += [min(k, 6)] * len(r)
        hand = model.frames[robot.frame_id("panda_hand")]
        if hand.parentJoint != 7:
            raise ValueError("panda_hand is not carried by panda_joint7 in the Pinocchio model")
        return SweepModel(
            np.asarray(joint_ids), np.concatenate(centres), np.concatenate(radii), np.asarray(joint_of),
            hand.placement.homogeneous,
        )

    def axis_radii(self, q_arm: np.ndarray, fingers: float, attached: tuple | None) -> np.ndarray:
        """``(N, 7)`` for arm configurations ``(N, 7)``: per arm joint, an upper bound (m) on the distance
        from its axis of any point of the bodies after it, the carried object included (``attached``:
        spheres in the hand frame)."""
        import pinocchio as pin

        from .robot import panda

        robot = panda()
        model, data = robot.model, robot.data
        q_arm = np.atleast_2d(np.asarray(q_arm, dtype=np.float64))
        n = q_arm.shape[0]
        q = np.empty(robot.nq)
        q[7:] = fingers
        joints = np.empty((n, model.njoints, 4, 4))
        for c in range(n):
            q[:7] = q_arm[c]
            pin.forwardKinematics(model, data, q)
            for j in range(1, model.njoints):
                joints[c, j] = data.oMi[j].homogeneous
        rot, trans = joints[:, :, :3, :3], joints[:, :, :3, 3]
        ids = self.joint_ids
        centres = np.einsum("cnij,nj->cni", rot[:, ids], self.centres) + trans[:, ids]
        radii, joint_of = self.radii, self.joint_of
        if attached is not None and attached[1].size:
            local = attached[0] @ self.hand_in_joint7[:3, :3].T + self.hand_in_joint7[:3, 3]
            carried = np.einsum("cij,nj->cni", rot[:, 7], local) + trans[:, 7][:, None, :]
            centres = np.concatenate([centres, carried], axis=1)
            radii = np.concatenate([radii, attached[1]])
            joint_of = np.concatenate([joint_of, np.full(attached[1].size, 6)])
        origins = trans[:, 1:8]  # (N, 7, 3): Pinocchio's joint i is panda_joint{i}
        axes = rot[:, 1:8, :, 2]  # each rotates about its z
        d = centres[:, None, :, :] - origins[:, :, None, :]  # (N, 7, spheres, 3)
        along = np.einsum("cjnk,cjk->cjn", d, axes)
        dist = np.sqrt(np.maximum(np.einsum("cjnk,cjnk->cjn", d, d) - along * along, 0.0)) + radii
        distal = joint_of[None, :] >= np.arange(7)[:, None]
        return np.max(np.where(distal[None], dist, 0.0), axis=2)


def _hull_of(pieces):
    """The convex hull (a Drake ``Convex``) of shapes ``[(shape, X_OG)]`` in their common frame O, or None
    when a shape is neither a box, a sphere, a mesh nor a convex (then the pieces are used as they are)."""
    from pydrake.geometry import Box, Convex, Mesh, Sphere

    points = []
    for shape, X_OG in pieces:
        if isinstance(shape, (Convex, Mesh)):
            h = shape.GetConvexHull()
            local = np.array([h.vertex(i) for i in range(h.num_vertices())])
        elif isinstance(shape, Box):
            half = np.array([shape.width(), shape.depth(), shape.height()]) / 2.0
            local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        elif isinstance(shape, Sphere):
            # The sphere's bounding cube: encloses it.
            r = shape.radius()
            local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * r
        else:
            return None
        points.append(local @ X_OG.rotation().matrix().T + X_OG.translation())
    if not points:
        return None
    return Convex(np.concatenate(points).T, "attached_hull")


def _full(world: World, arm: np.ndarray) -> np.ndarray:
    arm = np.asarray(arm, dtype=np.float64)
    if arm.ndim != 2 or arm.shape[1] != 7:
        raise ValueError(f"configurations must have shape (N, 7), got {arm.shape}")
    if not np.all(np.isfinite(arm)):
        raise ValueError("configurations contain NaN or infinite values")
    base = world.state.get("q", world.base_q)
    full = np.tile(base, (arm.shape[0], 1))
    full[:, world.arm_index] = arm
    return full


def check(wid: int, arm: np.ndarray, joints: np.ndarray | None = None, joint_names: list | None = None) -> np.ndarray:
    """``(N,)`` bool, True where collision-free. ``joints`` ``(N, k)`` overrides ``joint_names`` per row
    (an articulated joint that moves with the gripper during an interaction)."""
    world = _world(wid)
    full = _full(world, arm)
    if joints is not None and joint_names:
        joints = np.asarray(joints, dtype=np.float64).reshape(full.shape[0], len(joint_names))
        for k, name in enumerate(joint_names):
            full[:, world.joint_index[name]] = joints[:, k]
    configs = [full[n] for n in range(full.shape[0])]
    return np.asarray(world.checker.CheckConfigsCollisionFree(configs, parallelize=len(configs) > 16), dtype=bool)


def colliding(request: dict) -> dict:
    """The robot-involved pairs in collision at one arm configuration (for failure reasons)."""
    world = _world(request["world"])
    full = _full(world, np.asarray([request["q"]]))[0]
    checker = world.checker
    ctx = checker.UpdatePositions(full)
    del ctx
    clearance = checker.CalcRobotClearance(full, 0.01)
    names = []
    plant = world.plant
    for k in range(clearance.size()):
        if clearance.distances()[k] <= 0.0:
            a = plant.get_body(clearance.robot_indices()[k])
            other = clearance.other_indices()[k]
            b = plant.get_body(other)
            model = plant.GetModelInstanceName(b.model_instance())
            names.append([a.name(), f"{model}/{b.name()}"])
    return {"pairs": sorted({tuple(n) for n in names})}


def min_clearance(request: dict) -> dict:
    """The smallest robot clearance (m, <= ``influence``) over arm configurations ``q``."""
    world = _world(request["world"])
    full = _full(world, np.asarray(request["q"], dtype=float))
    influence = float(request.get("influence", 0.1))
    best = influence
    for n in range(full.shape[0]):
        c = world.checker.CalcRobotClearance(full[n], influence)
        if c.size():
            best = min(best, float(np.min(c.distances())))
    return {"min_clearance_m": best}


def path_clear(wid: int, waypoints: np.ndarray, max_step_m: float, radii: np.ndarray, influence_m: float = 0.04) -> tuple:
    """Whether the piecewise-linear arm path through ``waypoints`` ``(M, 7)`` is collision-free, by
    conservative advancement. At an evaluated configuration the robot clearance ``d`` (over every checked
    pair, padding included, capped at ``influence_m`` at the waypoints and between ``INFLUENCE_MIN_M`` and
    ``INFLUENCE_MAX_M`` inside a leg) bounds how far any robot point may move without a collision. How far a joint motion moves a robot point is bounded per evaluated configuration
    (:func:`sweep_bound`): the bodies' distances from each joint axis there (:meth:`SweepModel.axis_radii`),
    grown by what the later joints can change them along the step, never more than the global bound
    ``sum(radii * |dq|)`` (``radii``: any robot point's largest distance from each axis).

    The path's ends are evaluated first (the last one first: a blocked path usually ends in the obstacle).
    Then, along the path, legs that stay inside the clearance ball of the last evaluated configuration
    (their global motion bounds summed since it) need no query: a densely sampled path, such as a timed
    trajectory or a Cartesian line, costs about one query per ball rather than one per waypoint. Where the
    ball ends inside a leg, the leg's end is evaluated; if the two balls do not meet, the leg's start is
    evaluated too and the leg's gaps are closed: a gap between two evaluated configurations is closed when
    their clearance balls cover it or when one of them bounds the motion across it by ``max_step_m`` (a
    dense step); otherwise it is split at the middle of the part the balls leave uncovered, or, next to a
    configuration closer than ``max_step_m`` to an obstacle, one dense step from it. So no robot point
    moves more than ``max_step_m`` between evaluated configurations unless the clearance proves the motion
    free, as with dense checking, but free space is crossed in far fewer evaluations, and a collision at an
    end or in the middle of a leg (where a shortcut cuts a corner) is found first. Clearances are cached
    per world state (an RRT tree node is the end of many edges).

    Returns ``(free, evaluations, index of the colliding edge or -1, the colliding configuration or None)``
    where evaluations counts the clearance queries made (cached ones are free)."""
    world = _world(wid)
    pts = np.asarray(waypoints, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 7 or pts.shape[0] < 1:
        raise ValueError(f"waypoints must have shape (M, 7), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("waypoints contain NaN or infinite values")
    if not max_step_m > 0.0:
        raise ValueError(f"max_step_m must be positive, got {max_step_m}")
    radii = np.asarray(radii, dtype=np.float64)
    checker = world.checker
    full = world.state.get("q", world.base_q).copy()
    arm_index = world.arm_index
    fingers = float(full[world.finger_index[0]])
    cache = world.clearances
    if len(cache) > CLEARANCE_CACHE_MAX:
        cache.clear()
    evaluations = 0

    def clearance(q: np.ndarray, influence: float = influence_m) -> float:
        """The robot clearance at ``q``, capped at ``influence`` (pairs farther are not computed)."""
        nonlocal evaluations
        key = (q.tobytes(), influence)
        d = cache.get(key)
        if d is None:
            full[arm_index] = q
            c = checker.CalcRobotClearance(full, influence)
            d = cache[key] = min(float(np.min(c.distances())) if c.size() else influence, influence)
            evaluations += 1
        return d

    m = pts.shape[0] - 1
    # The ends first (the last one first: a blocked path usually ends in the obstacle).
    known = {}
    for k in [m, 0] if m > 0 else [0]:
        known[k] = clearance(pts[k])
        if known[k] <= 0.0:
            return False, evaluations, max(k - 1, 0), pts[k].tolist()
    # Then along the path: legs inside the last evaluated configuration's clearance ball (by the global
    # bound on any robot point's motion, summed over the legs since it) are free without a query, so a
    # densely sampled path (a timed trajectory, a Cartesian line) costs one query per ball, not one per
    # waypoint. Where the ball ends inside a leg, the leg's end is evaluated; when the two balls do not
    # meet, the leg's start is evaluated too and the leg is advanced conservatively between them.
    legs = np.abs(np.diff(pts, axis=0)) @ radii
    covered = known[0]
    for k in range(m):
        g = float(legs[k])
        if g <= covered:
            covered -= g
            continue
        if k + 1 not in known:
            known[k + 1] = clearance(pts[k + 1])
            if known[k + 1] <= 0.0:
                return False, evaluations, k, pts[k + 1].tolist()
        d1 = known[k + 1]
        if covered + d1 >= g:
            covered = d1
            continue
        if k not in known:
            known[k] = clearance(pts[k])
            if known[k] <= 0.0:
                return False, evaluations, max(k - 1, 0), pts[k].tolist()
        d0 = known[k]
        covered = d1
        # Axis radii at the leg's ends (cached per state with the clearances); inside the leg bounded
        # from its nearer end.
        keys = [("radii", pts[j].tobytes()) for j in (k, k + 1)]
        missing = [j for j, key in enumerate(keys) if key not in cache]
        if missing:
            ends = pts[[k + j for j in missing]]
            for j, r in zip(missing, world.sweep.axis_radii(ends, fingers, world.attached_spheres)):
                cache[keys[j]] = r
        a, b = pts[k], pts[k + 1]
        bound = SweepBound(np.abs(b - a), radii, cache[keys[0]], cache[keys[1]])
        if bound.total <= 0.0:
            continue
        gaps = [(0.0, d0, bound.linear(0.0), 1.0, d1, bound.linear(1.0))]
        while gaps:
            t0, d0, a0, t1, d1, a1 = gaps.pop()
            h = t1 - t0
            reach0, reach1 = bound.reach(a0, d0), bound.reach(a1, d1)
            if h < reach0 + reach1 or min(bound.sweep(a0, h), bound.sweep(a1, h)) <= max_step_m + 1e-12:
                continue
            if d0 >= max_step_m and d1 >= max_step_m:
                t = 0.5 * (t0 + reach0 + t1 - reach1)
            elif d0 <= d1:
                t = t0 + bound.reach(a0, max_step_m)
            else:
                t = t1 - bound.reach(a1, max_step_m)
            q = a + (b - a) * t
            d = clearance(q, min(max(2.0 * min(d0, d1), INFLUENCE_MIN_M), INFLUENCE_MAX_M))
            if d <= 0.0:
                return False, evaluations, k, q.tolist()
            at = bound.linear(t)
            gaps.append((t, d, at, t1, d1, a1))
            gaps.append((t0, d0, a0, t, d, at))
    return True, evaluations, -1, None


class SweepBound:
    """Bounds on how far a robot point moves along a leg ``q(t) = a + t (b - a)``, ``t`` in [0, 1], with
    ``delta = |b - a|``, given the axis radii ``r_a``, ``r_b`` at its ends (:meth:`SweepModel.axis_radii`).

    Where the bodies after joint ``i`` lie within ``r_i`` of its axis, a parameter step ``h`` moves any
    point at most ``A h + B h^2 / 2``, ``A = sum_i delta_i r_i``, ``B = sum_i delta_i c_i`` with
    ``c_i = sum_{j > i} R_j delta_j``: a point's speed is at most ``sum_i delta_i`` times its distance from
    axis ``i``, and only the later joints change that distance, by at most ``R_j delta_j`` each per unit of
    ``t`` (``R``: the global radii, any robot point's largest distance from each axis). So inside the leg
    ``r_i(t) <= min(r_a,i + c_i t, r_b,i + c_i (1 - t), R_i)``. Never more than the global ``total h``,
    ``total = sum_i R_i delta_i``."""

    def __init__(self, delta: np.ndarray, global_radii: np.ndarray, r_a: np.ndarray, r_b: np.ndarray):
        self.delta = delta
        self.global_radii = global_radii
        self.later = np.concatenate([np.cumsum((global_radii * delta)[::-1])[::-1][1:], [0.0]])
        self.total = float(np.sum(global_radii * delta))
        self.b = float(np.sum(delta * self.later))
        self.r_a, self.r_b = r_a, r_b

    def linear(self, t: float) -> float:
        """``A`` at parameter ``t``."""
        r = np.minimum(np.minimum(self.r_a + self.later * t, self.r_b + self.later * (1.0 - t)), self.global_radii)
        return float(np.dot(self.delta, r))

    def sweep(self, a: float, h: float) -> float:
        """The largest displacement (m) over a parameter step ``h`` from a configuration with ``A = a``."""
        return min(a * h + 0.5 * self.b * h * h, self.total * h)

    def reach(self, a: float, distance: float) -> float:
        """The largest parameter step from a configuration with ``A = a`` that moves no point more than
        ``distance`` (m)."""
        if distance <= 0.0:
            return 0.0
        linear = distance / self.total
        if self.b <= 0.0:
            return max(linear, distance / a) if a > 0.0 else np.inf
        quadratic = 2.0 * distance / (a + np.sqrt(a * a + 2.0 * self.b * distance))
        return max(linear, quadratic)


#: Inside a leg, a clearance is queried up to twice the smaller clearance of the gap's ends, within
#: these (m): a query costs more the more pairs lie within its distance, so near obstacles a short one
#: suffices and in free space a long one crosses more per query (on the recorded Cup-to-Cabinet calls 16%
#: less time than 4 cm everywhere).
INFLUENCE_MIN_M = 0.015
INFLUENCE_MAX_M = 0.08

#: Cached clearances per world state at most (the cache is emptied beyond).
CLEARANCE_CACHE_MAX = 200_000
