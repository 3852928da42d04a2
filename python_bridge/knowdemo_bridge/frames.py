"""Frames of a video sampled at a fixed rate with their own timestamps (PyAV), as JPEG data URLs: what
``knowdemo extract`` shows a vision-language model.

Entry point: :func:`sample` (the JSON call for Rust: ``{"video", "fps_hz", "start_s"?, "end_s"?,
"max_width_px", "jpeg_quality"}``). A video that cannot be decoded raises
:class:`knowdemo_bridge.markers.TrackInputError`.
"""

from __future__ import annotations

import base64

from . import video as video_io
from .markers import TrackInputError


def _number(request: dict, key: str, default=None, positive: bool = False):
    value = request.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (positive and not value > 0):
        raise TrackInputError("<request>", f"$.{key}", f"expected a {'positive ' if positive else ''}number, found {value!r}")
    return float(value)


def sample(request: dict) -> dict:
    """Frames at ``start_s + k / fps_hz`` (the first decoded frame at or after each such time) within
    ``[start_s, end_s]`` (default: the whole video). Returns ``{"frames": [{"index", "t_s", "data_url"}],
    "duration_s", "width", "height"}``; ``duration_s`` is the time of the last frame decoded."""
    import cv2

    if "video" not in request:
        raise TrackInputError("<request>", "$.video", "missing field")
    fps = _number(request, "fps_hz", positive=True)
    if fps is None:
        raise TrackInputError("<request>", "$.fps_hz", "missing field")
    start = _number(request, "start_s")
    end = _number(request, "end_s")
    max_width = int(_number(request, "max_width_px", 1280, positive=True))
    quality = int(_number(request, "jpeg_quality", 85, positive=True))
    out, next_t, last_t, size = [], start, 0.0, (0, 0)
    for f in video_io.frames(request["video"], rgb=True):
        last_t = f.t_s
        size = (f.gray.shape[1], f.gray.shape[0])
        if next_t is None:
            next_t = f.t_s
        if end is not None and f.t_s > end + 1e-9:
            break
        if f.t_s + 1e-9 < next_t:
            continue
        image = f.gray
        if image.shape[1] > max_width:
            h = round(image.shape[0] * max_width / image.shape[1])
            image = cv2.resize(image, (max_width, h), interpolation=cv2.INTER_AREA)
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise RuntimeError(f"frame {f.index}: JPEG encoding failed")
        out.append({"index": f.index, "t_s": round(f.t_s, 6), "data_url": "data:image/jpeg;base64," + base64.b64encode(jpeg.tobytes()).decode("ascii")})
        while next_t <= f.t_s + 1e-9:
            next_t += 1.0 / fps
    return {"frames": out, "duration_s": round(last_t, 6), "width": size[0], "height": size[1]}
