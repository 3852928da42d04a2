"""Renders composited over a camera's background photo (knowdemo_bridge.scene.render_rgb), on the bundled
cup_in_drawer scene whose camera has a background and whose table is physics-only, against real Drake."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python_bridge"))

from bridge_data import bundled_scene, scene_request  # noqa: E402
from knowdemo_bridge import scene  # noqa: E402


def build(data: dict, renderer: bool = True) -> "scene.Built":
    r = scene_request(data)
    return scene.build(
        data,
        robot=False,
        renderer=renderer,
        time_step=r["time_step"],
        contact_model=r["contact_model"],
        sap_near_rigid_threshold=r["sap_near_rigid_threshold"],
        plant=r["plant"],
    )


@pytest.fixture(scope="module")
def task():
    data = bundled_scene("cup_in_drawer")
    b = build(data)
    yield data, b
    scene.release(b)


def labels_of(b, camera: dict) -> np.ndarray:
    from pydrake.geometry import ClippingRange, ColorRenderCamera, RenderCameraCore
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import CameraInfo

    info = CameraInfo(camera["width"], camera["height"], camera["fx"], camera["fy"], camera["cx"], camera["cy"])
    clip = scene.clip_range(scene_request({})["plant"])
    core = RenderCameraCore("vtk", info, ClippingRange(*clip), RigidTransform())
    X_WC = scene._matrix(camera["world_from_camera"])
    image = b.query_object().RenderLabelImage(ColorRenderCamera(core, False), b.scene_graph.world_frame_id(), X_WC)
    return np.array(image.data)[:, :, 0]


def photo(data: dict) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(data["camera"]["background"]["path"]).convert("RGB"))


def test_a_composited_frame_is_the_photo_where_the_label_image_is_empty_and_the_render_elsewhere(task):
    from pydrake.geometry import RenderLabel

    data, b = task
    camera = data["camera"]
    clip = scene.clip_range(scene_request(data)["plant"])
    composited = scene.render_rgb(b, camera, clip)
    plain = scene.render_rgb(b, {k: v for k, v in camera.items() if k != "background"}, clip)
    labels = labels_of(b, camera)
    bg = photo(data)
    assert composited.shape == plain.shape == bg.shape == (480, 640, 3)
    empty = np.isin(labels, [int(RenderLabel.kEmpty), int(RenderLabel.kDontCare), int(RenderLabel.kUnspecified)])
    assert 0.2 < empty.mean() < 0.95, empty.mean()  # the photo and the render both show
    assert np.array_equal(composited[empty], bg[empty])
    assert np.array_equal(composited[~empty], plain[~empty])
    # the render differs from the photo where the objects are, so the equalities above say something
    assert np.abs(plain[~empty].astype(int) - bg[~empty]).mean() > 10


def test_a_physics_only_entity_is_not_drawn_over_the_photo_but_still_collides(task):
    from pydrake.geometry import RenderLabel
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator

    data, b = task
    assert [e.id for e in b.spec.entities if e.physics_only] == ["table"]
    camera = data["camera"]
    clip = scene.clip_range(scene_request(data)["plant"])
    labels = labels_of(b, camera)
    table = labels == int(RenderLabel.kDontCare)
    assert table.mean() > 0.3, "the table fills much of the view"
    plain = scene.render_rgb(b, {k: v for k, v in camera.items() if k != "background"}, clip)
    composited = scene.render_rgb(b, camera, clip)
    # without a background the table is drawn as always; over the photo its pixels are the photo's
    assert np.abs(plain[table].astype(int) - photo(data)[table]).mean() > 10
    assert np.array_equal(composited[table], photo(data)[table])
    # its collision geometry is still there: a box on it rests, and pushed 5 mm into it is a penetration
    table_body = b.roots["table"]
    assert b.plant.GetCollisionGeometriesForBody(table_body)
    box = b.roots["box_1"]
    X = b.plant.EvalBodyPoseInWorld(b.plant_context, box)
    sim_b = build(data)
    try:
        simulator = Simulator(sim_b.diagram, sim_b.context)
        simulator.AdvanceTo(0.3)
        rest = sim_b.plant.EvalBodyPoseInWorld(sim_b.plant_context, sim_b.roots["box_1"])
        assert np.linalg.norm(rest.translation() - X.translation()) < 1e-3, "the table holds the box up"
    finally:
        scene.release(sim_b)
    sunk = RigidTransform(X.rotation(), X.translation() - [0.0, 0.0, 0.005])
    b.plant.SetFreeBodyPose(b.plant_context, box, sunk)
    try:
        pairs = {frozenset((p["a"].split("/")[0], p["b"].split("/")[0])) for p in scene.penetrations(b, 1e-3)}
    finally:
        b.plant.SetFreeBodyPose(b.plant_context, box, X)
    assert frozenset(("table", "box_1")) in pairs


def test_a_square_camera_sees_the_photo_through_its_own_intrinsics(task):
    data, b = task
    camera = data["camera"]
    same = scene.background_image(b, camera)
    assert np.array_equal(same, photo(data))
    # the recording camera (Rust's square_camera at 224): the wider side keeps its field of view
    s = 224 / 640
    square = {**camera, "width": 224, "height": 224, "fx": camera["fx"] * s, "fy": camera["fy"] * s, "cx": 112.0, "cy": 112.0}
    bg = scene.background_image(b, square)
    assert bg.shape == (224, 224, 3)
    assert scene.background_image(b, square) is bg, "loaded once per built scene and camera"
    # its middle rows are the photo shrunk by 640/224 (the photo's rows 80/0.35.. of the square image)
    from PIL import Image

    shrunk = np.asarray(Image.fromarray(photo(data)).resize((224, 168), Image.Resampling.BILINEAR)).astype(int)
    assert np.abs(bg[28:196].astype(int) - shrunk).mean() < 4
    composited = scene.render_rgb(b, square, scene.clip_range(scene_request(data)["plant"]))
    assert composited.shape == (224, 224, 3)


def test_the_committed_background_is_what_the_generator_writes():
    import importlib.util

    spec = importlib.util.spec_from_file_location("gen_background", ROOT / "scripts" / "gen_background.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert gen.main(["--check"]) == 0, "models/tasks/cup_in_drawer/background.jpg differs: rerun scripts/gen-background"
