"""Ground-truth marker videos rendered with Drake (RenderEngineVtk): boxes carrying printed fiducial markers
moved along known trajectories in front of a textured table, encoded as MP4, with the marker and camera files
that describe them, for testing and benchmarking the tracker (:mod:`knowdemo_bridge.track`).

:func:`render_video` renders any set of :class:`Body` along a pose function; :func:`demo` writes the bundled
scenario (a box moved 0.2 m and turned 30 degrees, hidden by a board for a while; a cabinet with two markers;
its drawer opened 0.2 m along its prismatic axis) and returns its ground truth.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .markers import MARKERS_FORMAT, camera_dict, dictionary, marker_image, pose_dict, pose_matrix


#: Texels per marker cell of the rendered marker textures: few, so that the renderer magnifies them (its
#: minified textures shrink a black square by a few tenths of a pixel, which the tracker would read as depth).
TEXTURE_PX_PER_CELL = 4
#: The rendered depth range (m): the near and far clipping distances of the videos' camera.
CLIP_M = (0.01, 10.0)


@dataclass
class Decal:
    """A textured rectangle ``2 half_w`` x ``2 half_h`` (m) in the z = 0 plane of ``body_from_decal``, facing
    +z, the image's top edge towards +y."""

    image: np.ndarray  # (H, W) uint8
    half_w: float
    half_h: float
    body_from_decal: np.ndarray


@dataclass
class Plate:
    """A printed marker: its black square is ``size_m`` wide inside a white quiet zone one cell wide; the plate
    lies in the z = 0 plane of ``body_from_marker`` (the marker frame of :mod:`knowdemo_bridge.markers`)."""

    dictionary: str
    id: int
    size_m: float
    body_from_marker: np.ndarray

    def decal(self) -> Decal:
        image = marker_image(self.dictionary, self.id, px_per_cell=TEXTURE_PX_PER_CELL)
        cells = dictionary(self.dictionary).markerSize + 4  # code cells, black border, quiet zone
        half = self.size_m / (cells - 2) * cells / 2
        return Decal(image, half, half, self.body_from_marker)


@dataclass
class Body:
    """A rigid body made of boxes ``(size_xyz, body_from_box, rgba)``, marker plates and other decals."""

    name: str
    boxes: list = field(default_factory=list)
    plates: list = field(default_factory=list)
    decals: list = field(default_factory=list)


def _quad_obj(path: Path, half_w: float, half_h: float) -> None:
    """A textured rectangle in its z = 0 plane facing +z, the texture's top edge at +y."""
    path.write_text(
        f"v {-half_w} {-half_h} 0\nv {half_w} {-half_h} 0\nv {half_w} {half_h} 0\nv {-half_w} {half_h} 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n"
    )


def _png(path: Path, gray: np.ndarray) -> None:
    import cv2

    cv2.imwrite(str(path), gray)


def clutter_texture(size_px: int = 1024, seed: int = 7) -> np.ndarray:
    """A grey table texture of random rectangles (a deterministic background for detection)."""
    rng = np.random.default_rng(seed)
    img = np.full((size_px, size_px), 150, np.uint8)
    for _ in range(160):
        x, y = rng.integers(0, size_px, 2)
        w, h = rng.integers(8, size_px // 8, 2)
        img[y : y + h, x : x + w] = int(rng.integers(60, 230))
    return img


class _Rig:
    """A Drake diagram of the bodies (free bodies, posed directly) with a VTK renderer; it offers what
    :func:`knowdemo_bridge.scene.render_rgb` needs."""

    def __init__(self, bodies: list, workdir: Path, world_decals: list):
        from pydrake.geometry import (
            Box,
            GeometryInstance,
            IllustrationProperties,
            MakeRenderEngineVtk,
            Mesh,
            PerceptionProperties,
            RenderEngineVtkParams,
            Rgba,
        )
        from pydrake.math import RigidTransform
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.multibody.tree import SpatialInertia
        from pydrake.systems.framework import DiagramBuilder

        def rigid(X):
            return RigidTransform(np.asarray(X, dtype=float))

        def textured(X, shape, name, texture):
            gi = GeometryInstance(rigid(X), shape, name)
            for props in (IllustrationProperties(), PerceptionProperties()):
                props.AddProperty("phong", "diffuse", Rgba(1, 1, 1, 1))
                if isinstance(props, PerceptionProperties):
                    props.AddProperty("phong", "diffuse_map", str(texture))
                    gi.set_perception_properties(props)
                else:
                    gi.set_illustration_properties(props)
            return gi

        def add_decals(body, name, decals):
            for k, decal in enumerate(decals):
                stem = f"{name}_decal{k}"
                _png(workdir / f"{stem}.png", decal.image)
                _quad_obj(workdir / f"{stem}.obj", decal.half_w, decal.half_h)
                plant.RegisterVisualGeometry(body, textured(decal.body_from_decal, Mesh(str(workdir / f"{stem}.obj")), stem, workdir / f"{stem}.png"))

        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        self.bodies = {}
        for b in bodies:
            body = plant.AddRigidBody(b.name, SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
            for k, (size, X_BG, rgba) in enumerate(b.boxes):
                plant.RegisterVisualGeometry(body, rigid(X_BG), Box(*size), f"{b.name}_box{k}", np.asarray(rgba, dtype=float))
            add_decals(body, b.name, [p.decal() for p in b.plates] + list(b.decals))
            self.bodies[b.name] = body
        add_decals(plant.world_body(), "world", world_decals)
        plant.Finalize()
        self.plant, self.scene_graph = plant, scene_graph
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)

    def query_object(self):
        return self.scene_graph.get_query_output_port().Eval(self.scene_graph.GetMyContextFromRoot(self.context))

    def pose(self, name: str, X_WB: np.ndarray) -> None:
        from pydrake.math import RigidTransform

        self.plant.SetFreeBodyPose(self.plant_context, self.bodies[name], RigidTransform(np.asarray(X_WB, dtype=float)))


def render_video(path, bodies: list, poses, camera: dict, fps: float, n_frames: int, world_decals=()) -> list[dict]:
    """Renders ``n_frames`` frames at ``fps`` (frame k at k / fps s) and encodes them as MP4 at ``path``.
    ``poses(t_s) -> {body name: world_from_body 4x4}``; ``camera``: Drake's ``width, height, fx, fy, cx, cy``
    and ``world_from_camera`` (4x4); ``world_decals``: :class:`Decal` fixed in the world (a table top).
    Returns the ground truth: per frame ``{"t_s", "poses"}``. A frame whose poses equal the previous frame's
    reuses its image (the renderer is deterministic)."""
    from . import scene
    from .video import write_mp4

    workdir = Path(tempfile.mkdtemp(prefix="knowdemo-markers-"))
    rig = _Rig(bodies, workdir, list(world_decals))
    cam = dict(camera)
    cam["world_from_camera"] = [float(v) for v in np.asarray(camera["world_from_camera"], dtype=float).reshape(-1)]
    truth = []

    def images():
        previous, image = None, None
        for k in range(n_frames):
            t = k / fps
            frame_poses = {n: np.asarray(X, dtype=float) for n, X in poses(t).items()}
            truth.append({"t_s": t, "poses": frame_poses})
            same = previous is not None and previous.keys() == frame_poses.keys() and all(np.array_equal(previous[n], X) for n, X in frame_poses.items())
            if not same:
                for name, X in frame_poses.items():
                    rig.pose(name, X)
                image = scene.render_rgb(rig, cam, CLIP_M)
            previous = frame_poses
            yield image

    try:
        write_mp4(path, images(), fps)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
        scene.release(rig)
    return truth


def opencv_camera(camera: dict, **extra) -> dict:
    """The camera file document of a Drake render camera. Drake puts pixel (0, 0)'s centre at (0.5, 0.5) and
    OpenCV at (0, 0): the principal point moves by half a pixel."""
    K = [[camera["fx"], 0, camera["cx"] - 0.5], [0, camera["fy"], camera["cy"] - 0.5], [0, 0, 1]]
    return camera_dict(camera["width"], camera["height"], K, [], camera.get("world_from_camera"), **extra)


# ---------------------------------------------------------------------------------------------------------
# a checkerboard for calibration


def checkerboard_texture(inner: tuple, px_per_square: int = 8) -> np.ndarray:
    """A checkerboard of ``inner`` = (columns, rows) inner corners with a white margin one square wide."""
    cols, rows = inner
    squares = np.indices((rows + 1, cols + 1)).sum(axis=0) % 2
    board = np.where(squares == 0, 0, 255).astype(np.uint8)
    board = np.pad(board, 1, constant_values=255)
    return np.kron(board, np.ones((px_per_square, px_per_square), np.uint8))


def checkerboard_video(path, width: int, height: int, inner=(9, 6), square_m: float = 0.025, views: int = 24, seed: int = 3) -> dict:
    """Renders ``views`` frames of a checkerboard held at varied distances and tilts before a camera with a
    60-degree horizontal field of view, encodes them as MP4 at ``path``; returns the camera's true camera
    file document."""
    cols, rows = inner
    image = checkerboard_texture(inner)
    half_w, half_h = (cols + 3) * square_m / 2, (rows + 3) * square_m / 2
    # the texture faces +z; the camera looks along +z, so the board is turned to face it
    board = Body("board", decals=[Decal(image, half_w, half_h, pose_matrix([0, 0, 0], [math.pi, 0, 0]))])
    fx = width / 2 / math.tan(math.radians(30.0))
    camera = {"width": width, "height": height, "fx": fx, "fy": fx, "cx": width / 2, "cy": height / 2, "world_from_camera": np.eye(4)}
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < views:
        z = rng.uniform(0.45, 0.75)
        X = pose_matrix([rng.uniform(-0.25, 0.25) * z, rng.uniform(-0.12, 0.12) * z, z], list(rng.uniform(-0.6, 0.6, 2)) + [rng.uniform(-0.3, 0.3)])
        corners = np.array([[sx * half_w, sy * half_h, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
        p = corners @ X[:3, :3].T + X[:3, 3]
        u, v = fx * p[:, 0] / p[:, 2] + width / 2, fx * p[:, 1] / p[:, 2] + height / 2
        if u.min() > 4 and v.min() > 4 and u.max() < width - 4 and v.max() < height - 4:
            poses.append(X)
    render_video(path, [board], lambda t: {"board": poses[min(views - 1, int(round(t * 10)))]}, camera, 10.0, views)
    return opencv_camera(camera)


# ---------------------------------------------------------------------------------------------------------
# the demo scenario


def _min_jerk(tau: float) -> float:
    tau = min(1.0, max(0.0, tau))
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


BOX = (0.12, 0.09, 0.1)
CABINET = (0.4, 0.3, 0.24)
DRAWER = (0.34, 0.28, 0.1)

#: The demo's box moves this far (m) along world x and turns this much (rad) about its z axis (and half as
#: much about its x axis).
BOX_TRAVEL_M = 0.2
BOX_TURN_RAD = math.radians(30.0)
#: The demo's box is lifted this much (m) as it moves (clear of the table as it tilts).
BOX_LIFT_M = 0.05
#: The demo's drawer opens this far (m) along the cabinet's -y axis (its prismatic axis).
DRAWER_TRAVEL_M = 0.2
#: Seconds over which the board hides the box's marker in the demo.
OCCLUDED_S = (1.3, 1.8)


def _front(x: float, y: float, z: float) -> np.ndarray:
    """A marker pose on a face whose outward normal is -y (z of the marker frame along -y, its y up)."""
    return pose_matrix([x, y - 2e-4, z], [math.pi / 2, 0.0, 0.0])


def demo_bodies() -> list:
    grey, wood, steel = (0.55, 0.55, 0.6, 1.0), (0.6, 0.45, 0.3, 1.0), (0.35, 0.38, 0.42, 1.0)
    w, d, h = CABINET
    return [
        Body("box", [(BOX, np.eye(4), grey)], [Plate("DICT_4X4_50", 3, 0.07, _front(0.0, -BOX[1] / 2, 0.0))]),
        Body(
            "cabinet",
            # a shell open at the front below a header board that carries two markers
            [
                ((w, d, 0.02), pose_matrix([0, 0, h / 2 - 0.01]), wood),
                ((w, d, 0.02), pose_matrix([0, 0, -h / 2 + 0.01]), wood),
                ((0.02, d, h), pose_matrix([w / 2 - 0.01, 0, 0]), wood),
                ((0.02, d, h), pose_matrix([-w / 2 + 0.01, 0, 0]), wood),
                ((w, 0.02, h), pose_matrix([0, d / 2 - 0.01, 0]), wood),
                ((w, 0.02, 0.08), pose_matrix([0, -d / 2 + 0.01, h / 2 - 0.04]), wood),
            ],
            [Plate("DICT_4X4_50", 1, 0.05, _front(-0.12, -d / 2, h / 2 - 0.04)), Plate("DICT_4X4_50", 2, 0.05, _front(0.12, -d / 2, h / 2 - 0.04))],
        ),
        Body("drawer", [(DRAWER, np.eye(4), steel)], [Plate("DICT_APRILTAG_36h11", 5, 0.06, _front(0.0, -DRAWER[1] / 2, 0.0))]),
        Body("board", [((0.24, 0.01, 0.22), np.eye(4), (0.2, 0.25, 0.3, 1.0))]),
    ]


def demo_camera(width: int, height: int) -> dict:
    """The demo's camera: a 60-degree horizontal field of view looking down at the table from about 1 m."""
    from .scene import look_at

    fx = width / 2 / math.tan(math.radians(30.0))
    X = look_at([0.0, -0.6, 0.45], [0.0, 0.1, 0.06]).GetAsMatrix4()
    return {"width": width, "height": height, "fx": fx, "fy": fx, "cx": width / 2, "cy": height / 2, "world_from_camera": X}


def demo_poses(duration_s: float):
    """World poses of the demo's bodies at t (s): the box and drawer move over the middle 80% of the clip."""
    cabinet = pose_matrix([0.2, 0.2, CABINET[2] / 2])
    drawer_closed = cabinet @ pose_matrix([0.0, -0.01, -0.05])
    X_WC = demo_camera(2, 2)["world_from_camera"]

    def poses(t: float) -> dict:
        s = _min_jerk((t / duration_s - 0.1) / 0.8)
        box = pose_matrix([-0.3 + BOX_TRAVEL_M * s, -0.05, BOX[2] / 2 + BOX_LIFT_M * s]) @ pose_matrix([0, 0, 0], [BOX_TURN_RAD * s * 0.5, 0.0, BOX_TURN_RAD * s])
        drawer = drawer_closed @ pose_matrix([0.0, -DRAWER_TRAVEL_M * s, 0.0])
        if OCCLUDED_S[0] <= t < OCCLUDED_S[1]:
            # the board floats between the camera and the box's marker, a third of the way from the box
            target = box[:3, 3]
            p = target + (X_WC[:3, 3] - target) / 3
            board = np.eye(4)
            board[:3, :3] = X_WC[:3, :3] @ pose_matrix([0, 0, 0], [math.pi / 2, 0, 0])[:3, :3]
            board[:3, 3] = p
        else:
            board = pose_matrix([0.0, 3.0, -2.0])
        return {"box": box, "cabinet": cabinet, "drawer": drawer, "board": board}

    return poses


def demo(out_dir, width: int = 1280, height: int = 720, fps: float = 30.0, duration_s: float = 3.0) -> dict:
    """Renders the demo to ``out_dir/demo.mp4`` with ``camera.json`` and ``markers.json`` beside it. Returns
    ``{"video", "camera", "markers", "truth": {track id: [(t_s, world_from_object 4x4)]}, "occluded_s"}``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    bodies = demo_bodies()
    cam = demo_camera(width, height)
    n = int(round(duration_s * fps))
    table = Decal(clutter_texture(), 0.6, 0.45, pose_matrix([0.0, 0.05, 0.0]))
    truth = render_video(out_dir / "demo.mp4", bodies, demo_poses(duration_s), cam, fps, n, [table])
    camera_doc = opencv_camera(cam, name="demo camera")
    extents = {"box": BOX, "cabinet": CABINET, "drawer": DRAWER}
    markers_doc = {
        "format": MARKERS_FORMAT,
        "dictionary": "DICT_4X4_50",
        "objects": [
            {"object": "box", "extent_m": list(BOX)},
            {"object": "cabinet", "extent_m": list(CABINET)},
            {"object": "cabinet", "part": "drawer", "extent_m": list(DRAWER)},
        ],
        "markers": [],
    }
    for b in bodies:
        for p in b.plates:
            entry = {"id": p.id, "object": "cabinet" if b.name == "drawer" else b.name, "size_m": p.size_m, "object_from_marker": pose_dict(p.body_from_marker)}
            if b.name == "drawer":
                entry["part"] = "drawer"
            if p.dictionary != markers_doc["dictionary"]:
                entry["dictionary"] = p.dictionary
            markers_doc["markers"].append(entry)
    (out_dir / "camera.json").write_text(json.dumps(camera_doc, indent=2) + "\n")
    (out_dir / "markers.json").write_text(json.dumps(markers_doc, indent=2) + "\n")
    return {
        "video": str(out_dir / "demo.mp4"),
        "camera": str(out_dir / "camera.json"),
        "markers": str(out_dir / "markers.json"),
        "truth": {name: [(f["t_s"], f["poses"][name]) for f in truth] for name in extents},
        "occluded_s": OCCLUDED_S,
        "extents": extents,
    }
