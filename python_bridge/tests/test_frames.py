"""knowdemo_bridge.frames: frames sampled at a rate with the video's own times, as JPEG data URLs."""

import base64

import cv2
import numpy as np
import pytest

from knowdemo_bridge import frames, video
from knowdemo_bridge.markers import TrackInputError


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("frames") / "v.mp4"
    video.write_mp4(path, (np.full((48, 64, 3), (8 * k) % 256, np.uint8) for k in range(61)), 30.0)
    return str(path)


def test_frames_follow_the_rate_and_decode_as_jpeg(clip):
    out = frames.sample({"video": clip, "fps_hz": 5.0, "max_width_px": 32, "jpeg_quality": 80})
    assert [f["index"] for f in out["frames"]] == list(range(0, 61, 6))
    assert out["duration_s"] == pytest.approx(2.0)
    data = out["frames"][1]["data_url"].split(",", 1)
    assert data[0] == "data:image/jpeg;base64"
    image = cv2.imdecode(np.frombuffer(base64.b64decode(data[1]), np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (24, 32, 3)


def test_a_clip_stays_inside_its_span(clip):
    out = frames.sample({"video": clip, "fps_hz": 10.0, "start_s": 0.5, "end_s": 1.0})
    times = [f["t_s"] for f in out["frames"]]
    assert times[0] == pytest.approx(0.5) and times[-1] <= 1.0 + 1e-6 and len(times) == 6


def test_bad_requests_name_the_field(tmp_path, clip):
    with pytest.raises(TrackInputError, match=r"\$\.fps_hz"):
        frames.sample({"video": clip, "fps_hz": 0})
    bad = tmp_path / "bad.mp4"
    bad.write_text("no")
    with pytest.raises(TrackInputError, match="cannot decode the video"):
        frames.sample({"video": str(bad), "fps_hz": 1.0})
