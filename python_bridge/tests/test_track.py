"""knowdemo_bridge.track end to end: a Drake-rendered MP4 of marker-carrying objects moved along known
trajectories (knowdemo_bridge.marker_video.demo), tracked from the file and compared with the ground truth."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python_bridge"))

from knowdemo_bridge import marker_video, track, video  # noqa: E402
from knowdemo_bridge.markers import invert  # noqa: E402

FPS = 30.0
DURATION_S = 3.0

#: Accuracy asked of the tracker where the marker is visible (medians over the visible frames).
POSITION_M = 0.005
ROTATION_DEG = 2.0


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return marker_video.demo(tmp_path_factory.mktemp("demo"), 640, 360, FPS, DURATION_S)


@pytest.fixture(scope="module")
def tracks(demo):
    return track.track_video(demo["video"], demo["camera"], demo["markers"])


def truth_at(demo, name: str, frame: int) -> np.ndarray:
    t, X = demo["truth"][name][frame]
    assert t == pytest.approx(frame / FPS)
    return X


def errors(samples, truth) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and rotation (deg) errors of samples against truth(frame) -> 4x4."""
    pos, rot = [], []
    for s in samples:
        X = truth(s["frame"])
        pos.append(np.linalg.norm(np.array(s["translation"]) - X[:3, 3]))
        rot.append(math.degrees(track.rotation_angle(track.quaternion_matrix(s["quaternion_wxyz"]), X[:3, :3])))
    return np.array(pos), np.array(rot)


def occluded_frames(demo) -> list[int]:
    lo, hi = demo["occluded_s"]
    return [k for k, (t, _) in enumerate(demo["truth"]["box"]) if lo <= t < hi]


def test_the_box_moves_as_asked_and_is_tracked_within_5_mm_and_2_degrees(demo, tracks):
    start, end = truth_at(demo, "box", 0), truth_at(demo, "box", len(demo["truth"]["box"]) - 1)
    # the ground truth itself: ~0.2 m of travel and ~30 degrees of turn, so an idle tracker cannot pass
    assert np.linalg.norm(end[:3, 3] - start[:3, 3]) > 0.19
    assert math.degrees(track.rotation_angle(start[:3, :3], end[:3, :3])) > 29.0

    box = tracks["box"]
    assert box["frame"] == "world" and box["object"] == "box" and "part" not in box
    pos, rot = errors(box["samples"], lambda f: truth_at(demo, "box", f))
    assert np.median(pos) <= POSITION_M, pos
    assert np.median(rot) <= ROTATION_DEG, rot
    assert pos.max() < 4 * POSITION_M and rot.max() < 4 * ROTATION_DEG
    assert all(0 <= s["reprojection_px"] <= track.MAX_REPROJECTION_PX for s in box["samples"])


def test_occluded_frames_are_gaps_and_every_visible_frame_has_a_sample(demo, tracks):
    hidden = occluded_frames(demo)
    assert len(hidden) >= 10
    box = tracks["box"]
    frames = [s["frame"] for s in box["samples"]]
    n = len(demo["truth"]["box"])
    assert sorted(set(frames) | set(hidden)) == list(range(n))
    assert not set(frames) & set(hidden)
    times = [t for t, _ in demo["truth"]["box"]]
    assert box["gaps"] == [{"start_s": round(times[hidden[0]], 6), "end_s": round(times[hidden[-1]], 6), "start_frame": hidden[0], "end_frame": hidden[-1]}]


def test_samples_carry_the_videos_own_timestamps(demo, tracks):
    decoded = [f.t_s for f in video.frames(demo["video"])]
    for doc in tracks.values():
        assert [s["t_s"] for s in doc["samples"]] == [round(decoded[s["frame"]], 6) for s in doc["samples"]]
        assert all(b["t_s"] > a["t_s"] for a, b in zip(doc["samples"], doc["samples"][1:]))


def test_the_cabinet_fuses_its_two_markers(demo, tracks):
    cabinet = tracks["cabinet"]
    assert "several markers fused" in cabinet["tracker"]
    assert len(cabinet["samples"]) == len(demo["truth"]["cabinet"])
    pos, rot = errors(cabinet["samples"], lambda f: truth_at(demo, "cabinet", f))
    assert np.median(pos) <= POSITION_M and np.median(rot) <= ROTATION_DEG


def test_the_drawer_opens_along_its_prismatic_axis(demo, tracks):
    drawer, cabinet = tracks["drawer"], tracks["cabinet"]
    assert drawer["object"] == "cabinet" and drawer["part"] == "drawer"
    cab = {s["frame"]: s for s in cabinet["samples"]}

    def pose(s):
        X = np.eye(4)
        X[:3, :3] = track.quaternion_matrix(s["quaternion_wxyz"])
        X[:3, 3] = s["translation"]
        return X

    opening, truth_opening, lateral = [], [], []
    for s in drawer["samples"]:
        if s["frame"] not in cab:
            continue
        rel = invert(pose(cab[s["frame"]])) @ pose(s)  # cabinet_from_drawer
        true_rel = invert(truth_at(demo, "cabinet", s["frame"])) @ truth_at(demo, "drawer", s["frame"])
        closed = invert(truth_at(demo, "cabinet", 0)) @ truth_at(demo, "drawer", 0)
        opening.append(closed[1, 3] - rel[1, 3])  # the drawer slides out along the cabinet's -y
        truth_opening.append(closed[1, 3] - true_rel[1, 3])
        lateral.append(np.linalg.norm((rel[:3, 3] - true_rel[:3, 3])[[0, 2]]))
    opening, truth_opening = np.array(opening), np.array(truth_opening)
    assert len(opening) == len(demo["truth"]["drawer"])
    assert truth_opening[-1] == pytest.approx(marker_video.DRAWER_TRAVEL_M, abs=1e-9)
    assert np.median(np.abs(opening - truth_opening)) <= POSITION_M
    assert np.median(lateral) <= POSITION_M
    assert opening[-1] == pytest.approx(marker_video.DRAWER_TRAVEL_M, abs=POSITION_M)


def test_camera_frame_and_smoothing_only_when_asked(demo, tracks):
    assert "smoothing: none" in tracks["box"]["tracker"]
    smooth = track.track_video(demo["video"], demo["camera"], demo["markers"], {"frame": "camera", "smoothing_window": 5})
    box = smooth["box"]
    assert box["frame"] == "camera"
    assert "centred moving average over 5 samples" in box["tracker"]
    # smoothing never fills a gap nor adds a sample
    assert [s["frame"] for s in box["samples"]] == [s["frame"] for s in tracks["box"]["samples"]]
    assert box["gaps"] == tracks["box"]["gaps"]
    camera = track.load_camera(demo["camera"])
    pos, rot = errors(box["samples"], lambda f: invert(camera.world_from_camera) @ truth_at(demo, "box", f))
    assert np.median(pos) <= POSITION_M and np.median(rot) <= ROTATION_DEG
    # smoothed translations differ from the measured ones (the option does something)
    diffs = [np.linalg.norm(np.array(a["translation"]) - (invert(camera.world_from_camera) @ np.r_[b["translation"], 1.0])[:3]) for a, b in zip(box["samples"], tracks["box"]["samples"])]
    assert max(diffs) > 1e-5


def test_written_track_files_have_the_documented_form(demo, tracks, tmp_path):
    out = track.track({"video": demo["video"], "camera": demo["camera"], "markers": demo["markers"], "out": str(tmp_path / "motion")})
    assert sorted(Path(f).name for f in out["files"]) == ["box.json", "cabinet.json", "drawer.json"]
    assert out["tracks"]["box"]["frames_without_pose"] == len(occluded_frames(demo))
    assert sorted(p.name for p in (tmp_path / "motion").iterdir()) == ["box.json", "cabinet.json", "drawer.json"]
    for f in out["files"]:
        doc = json.loads(Path(f).read_text())
        assert doc == tracks[doc["id"]]
        assert doc["format"] == "knowdemo.pose_track/1"
        assert set(doc) <= {"format", "id", "object", "part", "frame", "tracker", "extent_m", "samples", "gaps"}
        assert doc["extent_m"] == list(demo["extents"][doc["id"]])
        for s in doc["samples"]:
            assert set(s) == {"t_s", "frame", "translation", "quaternion_wxyz", "reprojection_px"}
            assert np.linalg.norm(s["quaternion_wxyz"]) == pytest.approx(1.0, abs=1e-6)
