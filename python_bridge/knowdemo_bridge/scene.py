"""The digital twin in Drake: a MultibodyPlant + SceneGraph of the robot and a scene's entities.

The scene comes from Rust as data, the ``scene`` of every request (``knowdemo::backend::scene::BridgeScene``):
``file`` (an identity, never opened), ``entities`` (``id``, ``urdf`` an absolute path, ``fixed``,
``world_from_entity`` the nominal pose as a row-major 4x4 list, ``joints`` the nominal joint positions,
``parts`` with their ``link`` and ``link_from_region`` 4x4 or null, ``physics_only`` when true: not drawn
over a camera's background), ``camera`` (the request camera format, with ``background`` when it has a photo)
and ``robot`` (``urdf``, ``base_link``, ``home``, ``fingers``: Rust fills in the Panda's where the scene file
leaves them out, and the whole block when it has none; null only from direct Python callers, and then a
request for the robot is an error). This module reads no scene file:
every entity's asset URDF goes through Drake's ``Parser`` (model instance named after the entity id), fixed
entities are welded at their poses, movable objects are free bodies, articulated joints come from the URDF;
each part with a region gets a ``FixedOffsetFrame`` named ``part:<name>`` on its link. A layout (the Rust
``Layout::to_json`` format: ``world_from_entity`` as row-major 4x4 lists, ``joint_positions`` by entity)
sets the state; without one the scene's nominal state is used.

The numeric settings come with the request too (Rust's ``SceneCallSettings`` and ``PlantSettings``; this
module has none of its own): ``time_step``, ``contact_model``, ``sap_near_rigid_threshold`` and ``plant``
(``penetration_allowance_m``, ``hydroelastic_modulus_pa``, ``hydroelastic_resolution_hint_m``,
``clip_near_m``, ``clip_far_m``); the rest check's ``duration_s``, ``penetration_report_m`` and
``sample_period_s``.

Calls offered to Rust through the JSON API (``knowdemo_ffi::json::call``): :func:`part_poses`,
:func:`check_rest`, :func:`render`, :func:`describe` (and :mod:`.replay` builds on :func:`build`). Poses cross as row-major 4x4 lists in the world frame
(the robot base).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .robot import ARM_JOINTS, FINGER_JOINTS

PROJECT_ROOT = Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------------------------------------------------
# the scene as Rust sends it


def _matrix(values) -> "RigidTransform":  # noqa: F821
    from pydrake.math import RigidTransform, RotationMatrix

    m = np.asarray(values, dtype=float).reshape(4, 4)
    # re-orthonormalise (the matrix crossed as decimal numbers)
    u, _, vt = np.linalg.svd(m[:3, :3])
    r = u @ vt
    return RigidTransform(RotationMatrix(r), m[:3, 3])


def _to_list(X) -> list[float]:
    return [float(x) for x in X.GetAsMatrix4().reshape(-1)]


def look_at(eye, target, up=(0.0, 0.0, 1.0)):
    """The camera pose (Drake convention: +x right, +y down, +z forward) looking from eye at target."""
    from pydrake.math import RigidTransform, RotationMatrix

    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), eye)


@dataclass
class PartSpec:
    name: str
    link: str
    link_from_region: list | None  # row-major 4x4, or None: the part is its link's frame


@dataclass
class EntitySpec:
    id: str
    urdf: Path
    fixed: bool
    world_from_entity: list  # row-major 4x4 at the nominal state
    joints: dict
    parts: list
    physics_only: bool = False  # collides and supports, not drawn over a camera's background


@dataclass
class SceneSpec:
    file: str
    entities: list
    camera: dict
    robot: dict | None

    def entity(self, id: str) -> EntitySpec:
        for e in self.entities:
            if e.id == id:
                return e
        raise KeyError(f"{self.file}: no entity {id!r}")


def scene_spec(data: dict) -> SceneSpec:
    """The scene of a request (Rust's ``BridgeScene``)."""
    entities = [
        EntitySpec(
            id=e["id"],
            urdf=Path(e["urdf"]),
            fixed=bool(e["fixed"]),
            world_from_entity=list(e["world_from_entity"]),
            joints=dict(e["joints"]),
            parts=[PartSpec(p["name"], p["link"], p["link_from_region"]) for p in e["parts"]],
            physics_only=bool(e.get("physics_only", False)),
        )
        for e in data["entities"]
    ]
    return SceneSpec(file=str(data["file"]), entities=entities, camera=dict(data["camera"]), robot=data.get("robot"))


def nominal_layout(spec: SceneSpec) -> dict:
    """The scene's own state, in the Rust ``Layout::to_json`` format (every entity present)."""
    return {
        "seed": None,
        "world_from_entity": {e.id: list(e.world_from_entity) for e in spec.entities},
        "joint_positions": {e.id: dict(e.joints) for e in spec.entities if e.joints},
    }


# ---------------------------------------------------------------------------------------------------------
# building the plant


def robot_urdf(spec: SceneSpec | None = None) -> Path:
    """The prepared Panda: ``knowdemo_bridge.paths`` when present, else the scene's ``robot.urdf``, else
    ``models/prepared/panda/panda.urdf``."""
    try:
        from . import paths  # the lead's module (scripts/setup)

        p = Path(paths.panda_urdf())
        if p.is_file():
            return p
    except ImportError:
        pass
    if spec is not None and spec.robot and Path(spec.robot["urdf"]).is_file():
        return Path(spec.robot["urdf"])
    return PROJECT_ROOT / "models" / "prepared" / "panda" / "panda.urdf"


def robot_available(spec: SceneSpec | None = None) -> bool:
    return robot_urdf(spec).is_file()


def _add_robot(plant, scene_graph, spec):
    from .drake_robot import add_panda, apply_disabled_pairs

    urdf = robot_urdf(spec)
    if not urdf.is_file():
        raise FileNotFoundError(f"the prepared Panda URDF is missing: {urdf} (fix: run scripts/setup)")
    if spec.robot is None:
        raise ValueError(f"{spec.file}: the scene has no robot block")
    base = spec.robot["base_link"]
    instance = add_panda(plant, urdf=urdf, base_link=base)
    pairs_file = urdf.parent / "disabled_pairs.json"
    if pairs_file.is_file():
        apply_disabled_pairs(plant, scene_graph, instance, pairs_file)
    return instance


def root_body(plant, instance):
    """The body of a model instance that is no joint's child (the asset's root link)."""
    bodies = [plant.get_body(b) for b in plant.GetBodyIndices(instance)]
    children = {plant.get_joint(j).child_body().index() for j in plant.GetJointIndices(instance)}
    (root,) = [b for b in bodies if b.index() not in children]
    return root


def _default_hydroelastic(plant, scene_graph, instance, compliant: bool, settings: dict) -> int:
    """Gives every collision geometry of the instance that has no hydroelastic properties compliant (free
    objects, modulus ``hydroelastic_modulus_pa``) or rigid (furniture) ones, so that a user's asset without
    Drake extensions rests on flat faces instead of rocking on one contact point. Returns how many
    geometries were changed."""
    from pydrake.geometry import (
        AddCompliantHydroelasticProperties,
        AddRigidHydroelasticProperties,
        ProximityProperties,
        RoleAssign,
    )

    inspector = scene_graph.model_inspector()
    changed = 0
    for b in plant.GetBodyIndices(instance):
        for gid in plant.GetCollisionGeometriesForBody(plant.get_body(b)):
            old = inspector.GetProximityProperties(gid)
            if old is not None and old.HasProperty("hydroelastic", "compliance_type"):
                continue
            props = ProximityProperties(old) if old is not None else ProximityProperties()
            hint = float(settings["hydroelastic_resolution_hint_m"])
            if compliant:
                AddCompliantHydroelasticProperties(hint, float(settings["hydroelastic_modulus_pa"]), props)
            else:
                AddRigidHydroelasticProperties(hint, props)
            scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)
            changed += 1
    return changed


def _label_dont_care(plant, scene_graph, instance) -> None:
    """Gives every visual geometry of the instance the render label ``kDontCare``: it is drawn in colour
    images as before (and hides what is behind it, as the real one does), and its pixels take the photo in
    images composited over a background (:func:`render_rgb`). Its collision geometry is untouched."""
    from pydrake.geometry import PerceptionProperties, RenderLabel, Role

    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    for b in plant.GetBodyIndices(instance):
        for gid in plant.GetVisualGeometriesForBody(plant.get_body(b)):
            old = inspector.GetPerceptionProperties(gid)
            if old is None:
                continue
            props = PerceptionProperties(old)
            props.UpdateProperty("label", "id", RenderLabel.kDontCare)
            scene_graph.RemoveRole(source, gid, Role.kPerception)
            scene_graph.AssignRole(source, gid, props)


@dataclass
class Built:
    spec: SceneSpec
    diagram: object
    plant: object
    scene_graph: object
    context: object
    plant_context: object
    instances: dict  # entity id -> ModelInstanceIndex
    roots: dict  # entity id -> root Body
    part_frames: dict  # "entity/part" -> Frame
    robot: object | None  # ModelInstanceIndex
    layout: dict
    backgrounds: dict = field(default_factory=dict)  # (path, camera intrinsics) -> (H, W, 3) uint8 photo

    def query_object(self):
        sg_context = self.scene_graph.GetMyContextFromRoot(self.context)
        return self.scene_graph.get_query_output_port().Eval(sg_context)


def build(
    scene: dict,
    layout: dict | None = None,
    *,
    robot: bool,
    renderer: bool,
    time_step: float,
    contact_model: str,
    sap_near_rigid_threshold: float,
    plant: dict,
    before_finalize=None,
    before_build=None,
) -> Built:
    """The diagram of ``scene`` (Rust's ``BridgeScene``; the present entities of ``layout``, all entities for
    the nominal layout), with the Panda welded at the origin when ``robot``; a VTK renderer named ``vtk``
    when ``renderer``. A discrete SAP plant of step ``time_step`` (s) with ``contact_model``,
    ``sap_near_rigid_threshold`` and the ``plant`` settings (see the module docstring).

    ``before_finalize(plant, scene_graph, robot_instance, instances)`` runs just before ``plant.Finalize()``
    (actuator gains, gravity per model instance, joint damping: what the contact simulation sets);
    ``before_build(builder, plant, scene_graph)`` just before the diagram is built (a visualiser)."""
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.tree import FixedOffsetFrame
    from pydrake.systems.framework import DiagramBuilder

    spec = scene_spec(scene)
    layout = layout or nominal_layout(spec)
    poses = layout.get("world_from_entity", {})
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(
        time_step=float(time_step),
        discrete_contact_approximation="sap",
        contact_model=str(contact_model),
        penetration_allowance=float(plant["penetration_allowance_m"]),
        sap_near_rigid_threshold=float(sap_near_rigid_threshold),
    )
    mbp, scene_graph = AddMultibodyPlant(config, builder)
    if renderer:
        from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams

        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    instances, roots, frames = {}, {}, {}
    for e in spec.entities:
        if e.id not in poses:
            continue
        (inst,) = Parser(mbp, e.id).AddModels(str(e.urdf))
        root = root_body(mbp, inst)
        if e.fixed:
            mbp.WeldFrames(mbp.world_frame(), root.body_frame(), _matrix(poses[e.id]))
        instances[e.id], roots[e.id] = inst, root
        _default_hydroelastic(mbp, scene_graph, inst, not e.fixed, plant)
        if renderer and e.physics_only:
            _label_dont_care(mbp, scene_graph, inst)
        for part in e.parts:
            link_frame = mbp.GetBodyByName(part.link, inst).body_frame()
            if part.link_from_region is None:
                frames[f"{e.id}/{part.name}"] = link_frame
                continue
            X_LR = _matrix(part.link_from_region)
            frames[f"{e.id}/{part.name}"] = mbp.AddFrame(FixedOffsetFrame(f"part:{part.name}", link_frame, X_LR))
    robot_instance = _add_robot(mbp, scene_graph, spec) if robot else None
    if before_finalize is not None:
        before_finalize(mbp, scene_graph, robot_instance, instances)
    mbp.Finalize()
    if before_build is not None:
        before_build(builder, mbp, scene_graph)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = mbp.GetMyMutableContextFromRoot(context)
    built = Built(spec, diagram, mbp, scene_graph, context, plant_context, instances, roots, frames, robot_instance, layout)
    set_layout(built, layout)
    return built


def _set_joint(joint, ctx, q: float) -> None:
    if hasattr(joint, "set_translation"):
        joint.set_translation(ctx, q)
    else:
        joint.set_angle(ctx, q)


def set_layout(built: Built, layout: dict) -> None:
    """Sets free-body poses, articulated joint positions and the robot's home configuration."""
    plant, ctx = built.plant, built.plant_context
    poses = layout.get("world_from_entity", {})
    joints = layout.get("joint_positions", {})
    for e in built.spec.entities:
        inst = built.instances.get(e.id)
        if inst is None:
            continue
        if not e.fixed:
            plant.SetFreeBodyPose(ctx, built.roots[e.id], _matrix(poses[e.id]))
        for name, q in joints.get(e.id, {}).items():
            _set_joint(plant.GetJointByName(name, inst), ctx, float(q))
    if built.robot is not None:
        r = built.spec.robot
        for name, q in zip(ARM_JOINTS, r["home"]):
            _set_joint(plant.GetJointByName(name, built.robot), ctx, float(q))
        for name in FINGER_JOINTS:
            if plant.HasJointNamed(name, built.robot):
                _set_joint(plant.GetJointByName(name, built.robot), ctx, float(r["fingers"]))


def _geometry_label(built: Built, gid) -> str:
    inspector = built.scene_graph.model_inspector()
    body = built.plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
    model = built.plant.GetModelInstanceName(body.model_instance()).split("::")[0]
    return f"{model}/{body.name()}/{inspector.GetName(gid).split('::')[-1]}"


def penetrations(built: Built, report_m: float) -> list[dict]:
    """Contact pairs penetrating deeper than ``report_m`` (m), deepest first."""
    out = []
    for p in built.query_object().ComputePointPairPenetration():
        if p.depth > report_m:
            out.append({"a": _geometry_label(built, p.id_A), "b": _geometry_label(built, p.id_B), "depth_m": float(p.depth)})
    return sorted(out, key=lambda d: -d["depth_m"])


# ---------------------------------------------------------------------------------------------------------
# the JSON calls


def built_from(request: dict, renderer: bool = False, before_build=None) -> Built:
    """The diagram of a scene call's request (its ``scene``, ``layout``, ``robot`` and plant settings)."""
    return build(
        request["scene"],
        request.get("layout"),
        robot=bool(request["robot"]),
        renderer=renderer,
        time_step=request["time_step"],
        contact_model=request["contact_model"],
        sap_near_rigid_threshold=request["sap_near_rigid_threshold"],
        plant=request["plant"],
        before_build=before_build,
    )


def part_poses(request: dict) -> dict:
    """``{"links": {"entity/link": 4x4}, "parts": {"entity/part": 4x4}, "robot": bool}`` at the layout."""
    built = built_from(request)
    plant, ctx = built.plant, built.plant_context
    links = {}
    for eid, inst in built.instances.items():
        for b in plant.GetBodyIndices(inst):
            body = plant.get_body(b)
            links[f"{eid}/{body.name()}"] = _to_list(plant.EvalBodyPoseInWorld(ctx, body))
    parts = {name: _to_list(frame.CalcPoseInWorld(ctx)) for name, frame in built.part_frames.items()}
    return {"links": links, "parts": parts, "robot": built.robot is not None}


def _body_corners(built: Built, body) -> np.ndarray:
    """The 8 corners (body frame) of the bounding box of a body's collision geometry (origin if none)."""
    from pydrake.geometry import Box, Convex, Mesh

    inspector = built.scene_graph.model_inspector()
    pts = []
    for gid in built.plant.GetCollisionGeometriesForBody(body):
        shape = inspector.GetShape(gid)
        X_BG = inspector.GetPoseInFrame(gid)
        if isinstance(shape, Box):
            h = np.array([shape.width(), shape.depth(), shape.height()]) / 2
            local = np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        elif isinstance(shape, (Mesh, Convex)):
            hull = shape.GetConvexHull()
            local = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        else:
            local = np.zeros((1, 3))
        pts.append((X_BG.GetAsMatrix4() @ np.vstack([local.T, np.ones(len(local))]))[:3].T)
    if not pts:
        return np.zeros((1, 3))
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def check_rest(request: dict) -> dict:
    """Penetrations deeper than ``penetration_report_m`` at t = 0 and, over ``duration_s`` of simulation
    with nothing commanded (the robot locked at home), sampled every ``sample_period_s``, the largest
    displacement of each entity's bodies (bounding-box corners, m) and the largest change of each
    articulated joint."""
    from pydrake.systems.analysis import Simulator

    built = built_from(request)
    plant, ctx = built.plant, built.plant_context
    duration = float(request["duration_s"])
    pen = penetrations(built, float(request["penetration_report_m"]))
    if built.robot is not None:
        for j in plant.GetJointIndices(built.robot):
            joint = plant.get_joint(j)
            if joint.num_positions() == 1:
                joint.Lock(ctx)
    tracked = []
    for eid, inst in built.instances.items():
        for b in plant.GetBodyIndices(inst):
            body = plant.get_body(b)
            corners = _body_corners(built, body)
            X0 = plant.EvalBodyPoseInWorld(ctx, body).GetAsMatrix4()
            tracked.append((eid, body, corners, (X0[:3, :3] @ corners.T).T + X0[:3, 3]))
    joints = []
    for eid, inst in built.instances.items():
        for j in plant.GetJointIndices(inst):
            joint = plant.get_joint(j)
            if joint.num_positions() == 1 and joint.type_name() in ("prismatic", "revolute"):
                joints.append((f"{eid}/{joint.name()}", joint, float(joint.GetOnePosition(ctx))))
    disp = {eid: 0.0 for eid in built.instances}
    motion = {name: 0.0 for name, _, _ in joints}
    simulator = Simulator(built.diagram, built.context)
    simulator.Initialize()
    steps = max(1, int(round(duration / float(request["sample_period_s"]))))
    for k in range(1, steps + 1):
        simulator.AdvanceTo(duration * k / steps)
        for eid, body, corners, start in tracked:
            X = plant.EvalBodyPoseInWorld(ctx, body).GetAsMatrix4()
            now = (X[:3, :3] @ corners.T).T + X[:3, 3]
            disp[eid] = max(disp[eid], float(np.linalg.norm(now - start, axis=1).max()))
        for name, joint, q0 in joints:
            motion[name] = max(motion[name], abs(float(joint.GetOnePosition(ctx)) - q0))
    return {
        "duration_s": duration,
        "robot": built.robot is not None,
        "penetrations": pen,
        "max_displacement_m": disp,
        "max_joint_motion": motion,
    }


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Writes an (H, W, 3) uint8 array as an 8-bit RGB PNG (zlib only, no imaging library)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)


def clip_range(plant: dict) -> tuple:
    """The render clipping distances (m) of a request's ``plant`` settings."""
    return (plant["clip_near_m"], plant["clip_far_m"])


def render_rgb(built: Built, camera: dict, clip_m: tuple) -> np.ndarray:
    """Renders the built scene (needs ``renderer=True``) from a camera in the request format, between the
    near and far clipping distances ``clip_m`` (m); (H, W, 3) uint8.

    A camera with a ``background`` (Rust's ``Camera::to_json``: the photo's ``path`` and the intrinsics
    it was taken with) gives the composited image: the photo (:func:`background_image`) wherever Drake's
    label image is empty, don't-care (physics-only entities) or unspecified, the colour render elsewhere."""
    from pydrake.geometry import ClippingRange, ColorRenderCamera, RenderCameraCore
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import CameraInfo

    info = CameraInfo(int(camera["width"]), int(camera["height"]), float(camera["fx"]), float(camera["fy"]), float(camera["cx"]), float(camera["cy"]))
    core = RenderCameraCore("vtk", info, ClippingRange(float(clip_m[0]), float(clip_m[1])), RigidTransform())
    cam = ColorRenderCamera(core, False)
    X_WC = _matrix(camera["world_from_camera"])
    query, world = built.query_object(), built.scene_graph.world_frame_id()
    rgb = np.array(query.RenderColorImage(cam, world, X_WC).data, copy=True)[:, :, :3]
    if not camera.get("background"):
        return rgb
    labels = np.array(query.RenderLabelImage(cam, world, X_WC).data, copy=False)[:, :, 0]
    return np.where(photo_mask(labels)[:, :, None], background_image(built, camera), rgb)


def photo_mask(labels: np.ndarray) -> np.ndarray:
    """The pixels of a label image that take the background photo: no geometry (``kEmpty``), a
    physics-only entity (``kDontCare``) or a geometry without a label (``kUnspecified``)."""
    from pydrake.geometry import RenderLabel

    reserved = [int(RenderLabel.kEmpty), int(RenderLabel.kDontCare), int(RenderLabel.kUnspecified)]
    return np.isin(labels, reserved)


def background_image(built: Built, camera: dict) -> np.ndarray:
    """The camera's background photo as the camera sees it, (H, W, 3) uint8, loaded once per built scene
    and camera intrinsics. The photo was taken at the pose of ``camera`` with the intrinsics in its
    ``background`` entry; a camera of the same size and intrinsics gets it unchanged, another one (the
    square recording camera) gets it resampled through the intrinsics (bilinear, antialiased when it
    shrinks), with the photo mirrored at its borders where the camera sees beyond it."""
    bg = camera["background"]
    size = (int(camera["width"]), int(camera["height"]))
    k = tuple(float(camera[n]) for n in ("fx", "fy", "cx", "cy"))
    key = (str(bg["path"]), size, k)
    if key in built.backgrounds:
        return built.backgrounds[key]
    from PIL import Image

    photo = Image.open(bg["path"]).convert("RGB")
    w0, h0 = int(bg["width"]), int(bg["height"])
    if photo.size != (w0, h0):
        raise ValueError(f"{bg['path']}: {photo.size[0]}x{photo.size[1]} pixels, expected {w0}x{h0}")
    k0 = tuple(float(bg[n]) for n in ("fx", "fy", "cx", "cy"))
    if size == (w0, h0) and k == k0:
        out = np.asarray(photo, dtype=np.uint8).copy()
    else:
        (fx, fy, cx, cy), (fx0, fy0, cx0, cy0) = k, k0
        # the camera's image edges in photo pixel coordinates (same pose: a change of intrinsics only)
        box = [cx0 - cx * fx0 / fx, cy0 - cy * fy0 / fy, cx0 + (size[0] - cx) * fx0 / fx, cy0 + (size[1] - cy) * fy0 / fy]
        pad = int(np.ceil(max(0.0, -box[0], -box[1], box[2] - w0, box[3] - h0))) + 1
        padded = Image.fromarray(np.pad(np.asarray(photo), ((pad, pad), (pad, pad), (0, 0)), mode="symmetric"))
        shifted = tuple(b + pad for b in box)
        out = np.asarray(padded.resize(size, Image.Resampling.BILINEAR, box=shifted), dtype=np.uint8).copy()
    built.backgrounds[key] = out
    return out


def render(request: dict) -> dict:
    """Renders the layout from ``camera`` (default: the scene's) to the PNG ``output``."""
    built = built_from(request, renderer=True)
    try:
        camera = request.get("camera") or built.spec.camera
        rgb = render_rgb(built, camera, clip_range(request["plant"]))
        robot = built.robot is not None
    finally:
        release(built)
    out = Path(request["output"])
    write_png(out, rgb)
    return {"path": str(out), "width": int(rgb.shape[1]), "height": int(rgb.shape[0]), "robot": robot}


def release(built: "Built") -> None:
    """Frees a built diagram (and its renderer) now, on this thread. Drake's Python objects hold reference
    cycles, so they would otherwise be freed by a later garbage collection on whichever thread runs it:
    a VTK renderer destroyed on another thread than the one that made it crashed a multi-threaded test
    binary (SIGSEGV)."""
    import gc

    built.__dict__.clear()
    gc.collect()


def describe(request: dict) -> dict:
    """What Drake made of the scene: per ``entity/joint`` its type, limits, axis and bodies; per
    ``entity/link`` its mass and whether it is a free body."""
    built = built_from(request)
    plant = built.plant
    joints, bodies = {}, {}
    for eid, inst in built.instances.items():
        for j in plant.GetJointIndices(inst):
            joint = plant.get_joint(j)
            if joint.type_name() not in ("prismatic", "revolute"):
                continue
            axis = joint.translation_axis() if joint.type_name() == "prismatic" else joint.revolute_axis()
            joints[f"{eid}/{joint.name()}"] = {
                "type": joint.type_name(),
                "lower": float(joint.position_lower_limits()[0]),
                "upper": float(joint.position_upper_limits()[0]),
                "axis": [float(a) for a in axis],
                "parent": joint.parent_body().name(),
                "child": joint.child_body().name(),
                "damping": float(joint.default_damping()),
            }
        for b in plant.GetBodyIndices(inst):
            body = plant.get_body(b)
            bodies[f"{eid}/{body.name()}"] = {
                "mass_kg": float(body.default_mass()),
                "free": bool(body.is_floating_base_body()),
            }
    return {"joints": joints, "bodies": bodies, "robot": built.robot is not None}
