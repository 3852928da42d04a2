"""3-D replays of recorded episodes in Drake's Meshcat, exported as one static HTML page.

:func:`static_html` (a JSON call from Rust's ``knowdemo::backend::replay``) builds the scene's plant with the
Panda (:func:`.scene.build`), poses it frame by frame from an episode's recorded joint states, gripper width,
object poses and articulated joint positions (a drawer sliding, a door swinging) into a Meshcat recording, and returns ``Meshcat.StaticHtml()``: a page that inlines
Meshcat's script and the scene's meshes, so it opens from ``file://`` with no server and no network. The
Meshcat server it needs while recording listens on the loopback interface only and is kept for the
process's later replays.

The request: ``scene`` (Rust's ``BridgeScene``), ``layout`` (the attempt's x0, ``Layout::to_json``: it
places the furniture and sets the articulated joints' first positions), the plant settings of the scene calls (``time_step``, ``contact_model``,
``sap_near_rigid_threshold``, ``plant``: :func:`.scene.built_from`), ``frames`` (``time_s``: seconds per frame; ``q``: 7 arm joint
positions per frame, radians; ``gripper_width_m``: per frame, metres; ``objects``: per entity id a row-major
4x4 world-from-entity per frame; ``joints`` (optional): per ``<entity>/<joint>`` the joint's position per
frame, metres or radians; an episode recorded before the scene's joints were recorded has none, and its
joints stay where the layout put them) and ``camera`` (``eye`` and ``target`` in the world frame, metres, or null: the page opens looking from
the eye at the target).
The reply: ``{"html": str, "frames": int, "duration_s": float}``.
"""

from __future__ import annotations

import numpy as np

from . import scene as scene_mod
from .robot import ARM_JOINTS, FINGER_JOINTS

_MESHCAT = None


def _meshcat():
    """The process's Meshcat, started on loopback at its first use."""
    global _MESHCAT
    if _MESHCAT is None:
        from pydrake.geometry import Meshcat, MeshcatParams

        params = MeshcatParams()
        params.host = "localhost"
        _MESHCAT = Meshcat(params)
    return _MESHCAT


def _check_frames(frames: dict) -> int:
    n = len(frames["time_s"])
    if n == 0:
        raise ValueError("replay: the episode has no frames")
    if len(frames["q"]) != n or len(frames["gripper_width_m"]) != n:
        raise ValueError(f"replay: {n} frame times but {len(frames['q'])} joint and "
                         f"{len(frames['gripper_width_m'])} gripper samples")
    for eid, poses in frames["objects"].items():
        if len(poses) != n:
            raise ValueError(f"replay: {n} frame times but {len(poses)} poses of {eid!r}")
    for name, positions in frames.get("joints", {}).items():
        if len(positions) != n:
            raise ValueError(f"replay: {n} frame times but {len(positions)} positions of joint {name!r}")
    return n


def scene_joints(built, names) -> dict:
    """The plant's joints of ``<entity>/<joint>`` names (those of entities and joints the scene has)."""
    plant, out = built.plant, {}
    for name in names:
        eid, _, joint = name.partition("/")
        inst = built.instances.get(eid)
        if inst is not None and plant.HasJointNamed(joint, inst):
            out[name] = plant.GetJointByName(joint, inst)
    return out


def _with_camera_target(html: str, target) -> str:
    """``html`` with a script that points the viewer's orbit controls at ``target`` (world frame, metres).

    A static page keeps the camera's position (a property in the scene tree) but not its target, which
    Meshcat sends as a one-off ``set_target`` command: without it the view turns to Meshcat's default, the
    origin. Meshcat's viewer is y-up, so the world's (x, y, z) is (x, z, -y) there."""
    x, y, z = (float(v) for v in target)
    script = (
        "<script>(function () {\n"
        "  function aim() {\n"
        "    if (typeof viewer === 'undefined' || !viewer.controls) { setTimeout(aim, 50); return; }\n"
        f"    viewer.set_camera_target([{x!r}, {z!r}, {-y!r}]);\n"
        "    viewer.controls.update();\n"
        "    viewer.set_dirty();\n"
        "  }\n"
        "  aim();\n"
        "})();</script>\n"
    )
    at = html.rfind("</body>")
    return html[:at] + script + html[at:] if at >= 0 else html + script


def static_html(request: dict) -> dict:
    """The replay page of one episode (see the module docstring)."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

    frames = request["frames"]
    n = _check_frames(frames)
    meshcat = _meshcat()
    meshcat.Delete()
    holder = {}

    def add_visualizer(builder, plant, scene_graph):
        holder["vis"] = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams())

    built = scene_mod.built_from({**request, "robot": True}, before_build=add_visualizer)
    try:
        vis = holder["vis"]
        plant, ctx = built.plant, built.plant_context
        arm = [plant.GetJointByName(name, built.robot) for name in ARM_JOINTS]
        fingers = [plant.GetJointByName(name, built.robot) for name in FINGER_JOINTS
                   if plant.HasJointNamed(name, built.robot)]
        objects = {eid: poses for eid, poses in frames["objects"].items() if eid in built.roots}
        recorded = frames.get("joints", {})
        joints = scene_joints(built, recorded)
        vis_ctx = vis.GetMyContextFromRoot(built.context)
        vis.StartRecording(False)
        for k in range(n):
            built.context.SetTime(float(frames["time_s"][k]))
            for joint, q in zip(arm, frames["q"][k]):
                joint.set_angle(ctx, float(q))
            for joint in fingers:
                joint.set_translation(ctx, float(frames["gripper_width_m"][k]) / 2.0)
            for eid, poses in objects.items():
                plant.SetFreeBodyPose(ctx, built.roots[eid], scene_mod._matrix(poses[k]))
            for name, joint in joints.items():
                scene_mod._set_joint(joint, ctx, float(recorded[name][k]))
            vis.ForcedPublish(vis_ctx)
        vis.StopRecording()
        # the page opens at t = 0 and plays when asked (its play button or Meshcat's own controls)
        vis.get_mutable_recording().set_autoplay(False)
        vis.PublishRecording()
        camera = request.get("camera")
        if camera is not None:
            meshcat.SetCameraPose(np.asarray(camera["eye"], float), np.asarray(camera["target"], float))
        html = meshcat.StaticHtml()
        if camera is not None:
            html = _with_camera_target(html, camera["target"])
        vis.DeleteRecording()
    finally:
        scene_mod.release(built)
    return {"html": html, "frames": n, "duration_s": float(frames["time_s"][-1]) - float(frames["time_s"][0])}
