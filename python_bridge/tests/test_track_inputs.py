"""Bad input of the tracker and the calibration: each is a ValueError (TrackInputError or TrackingError) that
names the file, the field and the reason; plus the calibration itself on a rendered checkerboard video."""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python_bridge"))

from knowdemo_bridge import calibrate, marker_video, markers, track, video  # noqa: E402
from knowdemo_bridge.markers import TrackInputError  # noqa: E402

W, H = 320, 240

MARKERS = {
    "format": "knowdemo.markers/1",
    "dictionary": "DICT_4X4_50",
    "objects": [{"object": "box", "extent_m": [0.1, 0.1, 0.1]}, {"object": "cabinet", "part": "drawer", "extent_m": [0.3, 0.3, 0.1]}],
    "markers": [
        {"id": 3, "object": "box", "size_m": 0.05, "object_from_marker": {"xyz": [0, 0, 0.05]}},
        {"id": 5, "dictionary": "DICT_APRILTAG_36h11", "object": "cabinet", "part": "drawer", "size_m": 0.05, "object_from_marker": {"xyz": [0, -0.15, 0], "rpy": [1.5708, 0, 0]}},
    ],
}

CAMERA = {"format": "knowdemo.camera/1", "intrinsics": {"width": W, "height": H, "fx": 300.0, "fy": 300.0, "cx": 159.5, "cy": 119.5}}


def write(tmp_path: Path, name: str, doc) -> Path:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc, indent=2))
    return p


@pytest.fixture(scope="module")
def marker_clip(tmp_path_factory) -> Path:
    """Six grey frames showing marker 9 of DICT_4X4_50 (which MARKERS does not list)."""
    image = np.full((H, W, 3), 128, np.uint8)
    tag = markers.marker_image("DICT_4X4_50", 9, px_per_cell=12)
    image[60 : 60 + tag.shape[0], 100 : 100 + tag.shape[1]] = tag[..., None]
    path = tmp_path_factory.mktemp("clip") / "clip.mp4"
    video.write_mp4(path, [image] * 6, 30.0)
    return path


def edited(edit) -> dict:
    doc = copy.deepcopy(MARKERS)
    edit(doc)
    return doc


def expect(exc_type, match: str, fn, *args, **kwargs):
    with pytest.raises(exc_type) as info:
        fn(*args, **kwargs)
    assert isinstance(info.value, ValueError)
    assert match in str(info.value), str(info.value)
    return info.value


def test_the_valid_files_load():
    m = markers.load_markers(MARKERS, known_objects={"box": [], "cabinet": ["drawer"]})
    assert [t.track for t in m.tracks] == ["box", "drawer"]
    assert m.dictionaries() == ["DICT_4X4_50", "DICT_APRILTAG_36h11"]
    c = markers.load_camera(CAMERA)
    assert (c.width, c.height, c.world_from_camera) == (W, H, None)


@pytest.mark.parametrize(
    "edit, field, reason",
    [
        (lambda d: d["markers"][0].update(object="cup"), "$.markers[0].object", 'unknown object "cup"; expected one of box, cabinet.drawer'),
        (lambda d: d["markers"][1].update(part="door"), "$.markers[1].part", 'unknown object part "cabinet.door"'),
        (lambda d: d["markers"][0].update(id=50), "$.markers[0].id", "bad marker id 50; expected an integer in 0..49"),
        (lambda d: d["markers"][0].update(id="3"), "$.markers[0].id", 'bad marker id "3"'),
        (lambda d: d["markers"][0].pop("size_m"), "$.markers[0].size_m", "missing field"),
        (lambda d: d["markers"][0].update(size_m=-0.05), "$.markers[0].size_m", "must be positive"),
        (lambda d: d["markers"][0].update(sise_m=0.05), "$.markers[0].sise_m", "unknown field"),
        (lambda d: d["markers"][0]["object_from_marker"].update(xyz=[0, 0]), "$.markers[0].object_from_marker.xyz", "expected a list of 3 numbers"),
        (lambda d: d["markers"][1].update(dictionary="DICT_APRILTAG_99h9"), "$.markers[1].dictionary", 'unknown marker dictionary "DICT_APRILTAG_99h9"'),
        (lambda d: d["markers"].append(dict(d["markers"][0], object="cabinet", part="drawer")), "$.markers[2].id", "marker 3 of DICT_4X4_50 is listed twice"),
        (lambda d: d["objects"].append({"object": "cup", "extent_m": [0.1, 0.1, 0.1]}), "$.objects[2]", "no marker sits on cup"),
        (lambda d: d["objects"][0].update(extent_m=[0.1, 0, 0.1]), "$.objects[0].extent_m[1]", "must be positive"),
        (lambda d: d.update(format="knowdemo.markers/2"), "$.format", 'unsupported format "knowdemo.markers/2"'),
        (lambda d: d.pop("markers"), "$.markers", "missing field"),
    ],
)
def test_a_bad_marker_file_names_the_file_field_and_reason(tmp_path, edit, field, reason):
    path = write(tmp_path, "markers.json", edited(edit))
    err = expect(TrackInputError, reason, markers.load_markers, path)
    assert err.file == str(path) and err.field == field
    assert str(err).startswith(f"{path}: {field}: ")


def test_a_marker_file_naming_an_object_the_task_does_not_know(tmp_path, marker_clip):
    path = write(tmp_path, "markers.json", MARKERS)
    camera = write(tmp_path, "camera.json", CAMERA)
    err = expect(TrackInputError, 'unknown object "box"; expected one of "cabinet", "cup"', track.track_video, marker_clip, camera, path, {"known_objects": {"cup": [], "cabinet": ["drawer"]}})
    assert err.field == "$.objects[0].object"
    expect(TrackInputError, 'object "cabinet" has no part "drawer"', markers.load_markers, path, {"box": [], "cabinet": ["door"]})


def test_malformed_json_gives_the_line_and_column(tmp_path):
    path = write(tmp_path, "markers.json", '{"format": "knowdemo.markers/1",\n  "objects": [,]}')
    expect(TrackInputError, f"{path}:2:15: not valid JSON", markers.load_markers, path)
    expect(TrackInputError, f"{tmp_path / 'absent.json'}: cannot read the file", markers.load_markers, tmp_path / "absent.json")


@pytest.mark.parametrize(
    "edit, field, reason",
    [
        (lambda d: d["intrinsics"].pop("fx"), "$.intrinsics.fx", "missing field"),
        (lambda d: d["intrinsics"].update(width=320.5), "$.intrinsics.width", "expected a positive integer"),
        (lambda d: d.update(distortion=[0.1, 0.2, 0.3]), "$.distortion", "expected a list of 0, 4, 5, 8, 12, 14 numbers"),
        (lambda d: d.update(world_from_camera={"rpy": [0, 0, 0]}), "$.world_from_camera.xyz", "missing field"),
    ],
)
def test_a_bad_camera_file_names_the_file_field_and_reason(tmp_path, edit, field, reason):
    doc = copy.deepcopy(CAMERA)
    edit(doc)
    path = write(tmp_path, "camera.json", doc)
    err = expect(TrackInputError, reason, markers.load_camera, path)
    assert (err.file, err.field) == (str(path), field)


def test_a_file_that_is_not_a_video(tmp_path):
    camera, marks = write(tmp_path, "camera.json", CAMERA), write(tmp_path, "markers.json", MARKERS)
    text = write(tmp_path, "notes.mp4", "this is not a video\n" * 50)
    err = expect(TrackInputError, "cannot decode the video", track.track_video, text, camera, marks)
    assert err.file == str(text)
    expect(TrackInputError, "no such video file", track.track_video, tmp_path / "absent.mp4", camera, marks)


def test_a_truncated_video(tmp_path, marker_clip):
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(marker_clip.read_bytes()[:600])
    camera, marks = write(tmp_path, "camera.json", CAMERA), write(tmp_path, "markers.json", MARKERS)
    expect(TrackInputError, "cannot decode the video", track.track_video, cut, camera, marks)


def test_a_camera_of_another_size_than_the_video(tmp_path, marker_clip):
    doc = copy.deepcopy(CAMERA)
    doc["intrinsics"].update(width=640, height=480)
    camera, marks = write(tmp_path, "camera.json", doc), write(tmp_path, "markers.json", MARKERS)
    err = expect(TrackInputError, f"the camera is 640x480 px but the video {marker_clip} is 320x240 px", track.track_video, marker_clip, camera, marks)
    assert err.field == "$.intrinsics"


def test_an_object_never_seen_names_the_markers_the_video_shows(tmp_path, marker_clip):
    camera, marks = write(tmp_path, "camera.json", CAMERA), write(tmp_path, "markers.json", MARKERS)
    err = expect(track.TrackingError, "track 'box' (box): none of its markers (DICT_4X4_50 3) was seen", track.track_video, marker_clip, camera, marks)
    assert "markers in the video: DICT_4X4_50 9" in str(err)
    # with allow_missing the unseen tracks are left out, not invented
    assert track.track_video(marker_clip, camera, marks, {"allow_missing": True}) == {}


def test_the_marker_the_clip_shows_is_tracked_when_listed(tmp_path, marker_clip):
    doc = edited(lambda d: d["markers"][0].update(id=9))
    doc["objects"].pop(1)
    doc["markers"].pop(1)
    tracks = track.track_video(marker_clip, write(tmp_path, "camera.json", CAMERA), write(tmp_path, "m.json", doc))
    assert [s["frame"] for s in tracks["box"]["samples"]] == list(range(6)) and tracks["box"]["gaps"] == []


@pytest.mark.parametrize(
    "options, reason",
    [
        ({"smoothing_window": 4}, "$.smoothing_window: expected an odd positive integer"),
        ({"max_reprojection_px": 0}, "$.max_reprojection_px: expected a positive number"),
        ({"frame": "table"}, '$.frame: expected "camera" or "world"'),
        ({"smoothing": 3}, "$.smoothing: unknown option"),
    ],
)
def test_bad_options(tmp_path, marker_clip, options, reason):
    camera, marks = write(tmp_path, "camera.json", CAMERA), write(tmp_path, "markers.json", MARKERS)
    expect(TrackInputError, reason, track.track_video, marker_clip, camera, marks, options)


def test_the_world_frame_needs_a_camera_pose(tmp_path, marker_clip):
    camera, marks = write(tmp_path, "camera.json", CAMERA), write(tmp_path, "markers.json", MARKERS)
    expect(TrackInputError, "$.world_from_camera: missing field (the `world` frame was asked for)", track.track_video, marker_clip, camera, marks, {"frame": "world"})


def test_variable_frame_rate_timestamps_are_kept(tmp_path):
    times = [0.0, 0.05, 0.1, 0.25, 0.3, 0.9]
    image = np.full((H, W, 3), 128, np.uint8)
    tag = markers.marker_image("DICT_4X4_50", 3, px_per_cell=12)
    image[60 : 60 + tag.shape[0], 100 : 100 + tag.shape[1]] = tag[..., None]
    clip = tmp_path / "vfr.mp4"
    video.write_mp4(clip, [image] * len(times), 30.0, times_s=times)
    tracks = track.track_video(clip, write(tmp_path, "camera.json", CAMERA), write(tmp_path, "markers.json", MARKERS), {"allow_missing": True})
    assert [s["t_s"] for s in tracks["box"]["samples"]] == times


# ---------------------------------------------------------------------------------------------------------
# calibration


@pytest.fixture(scope="module")
def board_clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("board") / "board.mp4"
    truth = marker_video.checkerboard_video(path, 640, 360, inner=(9, 6), square_m=0.025, views=20)
    return path, truth


def test_calibration_recovers_the_rendered_camera(board_clip, tmp_path):
    path, truth = board_clip
    out = calibrate.calibrate_request({"video": str(path), "board": {"inner_corners": [9, 6], "square_m": 0.025}, "out": str(tmp_path / "camera.json")})
    cam = markers.load_camera(out["file"])  # the written file is a valid camera file
    t = truth["intrinsics"]
    assert (cam.width, cam.height) == (640, 360)
    assert cam.K[0, 0] == pytest.approx(t["fx"], rel=0.01) and cam.K[1, 1] == pytest.approx(t["fy"], rel=0.01)
    assert abs(cam.K[0, 2] - t["cx"]) < 2.0 and abs(cam.K[1, 2] - t["cy"]) < 2.0
    assert out["camera"]["calibration"]["views"] == 20 and out["camera"]["calibration"]["rms_px"] < 0.5


def test_calibration_with_the_wrong_board_says_so(board_clip):
    path, _ = board_clip
    expect(TrackInputError, "the 12x8 board was found in 0 of 20 frames examined", calibrate.calibrate, path, {"inner_corners": [12, 8], "square_m": 0.025})
    expect(TrackInputError, "$.inner_corners: expected [columns, rows]", calibrate.calibrate, path, {"inner_corners": [9], "square_m": 0.025})
    expect(TrackInputError, "$.square_m: missing field", calibrate.calibrate, path, {"inner_corners": [9, 6]})


# ---------------------------------------------------------------------------------------------------------
# the planar ambiguity of one small marker


def test_the_previous_pose_resolves_the_planar_ambiguity_of_a_small_marker():
    import math

    cam = markers.load_camera(CAMERA)
    doc = edited(lambda d: None)
    doc["objects"].pop(1)
    doc["markers"].pop(1)
    mset = markers.load_markers(doc)
    spec = mset.markers[0]
    X = markers.pose_matrix([0.05, 0.02, 1.5], [math.pi + 0.3, 0.15, 0.3])  # a 0.05 m marker 1.5 m away: ~10 px
    exact = spec.corners_in_object() @ X[:3, :3].T + X[:3, 3]
    exact = exact @ cam.K.T
    exact = exact[:, :2] / exact[:, 2:]
    rng = np.random.default_rng(1)
    overruled = 0
    for _ in range(40):
        px = exact + rng.normal(0.0, 0.3, exact.shape)
        est = track._Estimator(cam, mset, track.Options())
        solutions = sorted(est._marker_solutions(spec, px), key=lambda s: s[1])
        assert len(solutions) == 2
        state = est.states["box"]
        state.last = (10, X)
        chosen = est._single(state, 11, spec, px).camera_from_object
        if solutions[1][1] - solutions[0][1] < track.AMBIGUITY_PX:
            closest = min(solutions, key=lambda s: track.rotation_angle(X[:3, :3], s[0][:3, :3]))[0]
            assert np.allclose(chosen, closest)
            overruled += not np.allclose(chosen, solutions[0][0])
        # a previous pose older than the memory is not used: the lower error wins
        state.last = (10, X)
        stale = est._single(state, 11 + track.AMBIGUITY_MEMORY_FRAMES, spec, px).camera_from_object
        assert np.allclose(stale, solutions[0][0])
    assert overruled > 0  # the noise made the wrong solution fit better at least once, and the prior fixed it


def test_the_json_calls_name_a_missing_field():
    expect(TrackInputError, "<request>: $.markers: missing field", track.track, {"video": "v.mp4", "camera": CAMERA})
    expect(TrackInputError, "<request>: $.board: missing field", calibrate.calibrate_request, {"video": "v.mp4"})
