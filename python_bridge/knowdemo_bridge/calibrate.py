"""Camera calibration from a video of a printed checkerboard (OpenCV ``findChessboardCorners`` +
``calibrateCamera``), written as a camera file (``knowdemo.camera/1``, see :mod:`knowdemo_bridge.markers`).

Record the board (a flat print, ``inner_corners`` = squares minus one along each side) filling different
parts of the image at different tilts (about 20 views spread over the clip are used); the same camera, focus
and resolution as the task video.

Entry points: :func:`calibrate` (the camera document) and :func:`calibrate_request` (the JSON call for Rust:
``{"video", "board": {"inner_corners": [cols, rows], "square_m"}, "out"?, "options"?}``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import video as video_io
from .markers import TrackInputError, Reader, camera_dict

#: Fewest views of the board a calibration accepts.
MIN_VIEWS = 6

#: Default most views given to calibrateCamera (evenly spaced over those found).
MAX_VIEWS = 30

OPTIONS = {
    "max_views": "most board views used (default 30)",
    "step": "examine every step-th frame (default: about 4 x max_views frames over the clip)",
}


def _board(board) -> tuple[int, int, float]:
    r = Reader("<board>")
    b = r.obj(board, "$", {"inner_corners", "square_m"})
    cols_rows = b["inner_corners"]
    if not isinstance(cols_rows, list) or len(cols_rows) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 2 for v in cols_rows):
        r.fail("$.inner_corners", f"expected [columns, rows] of inner corners, integers >= 2, found {json.dumps(cols_rows)}")
    return cols_rows[0], cols_rows[1], r.number(b["square_m"], "$.square_m", positive=True)


def _positive_int(options: dict, key: str, default: int | None) -> int | None:
    value = options.get(key, default)
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
        raise TrackInputError("<options>", f"$.{key}", f"expected a positive integer, found {value!r}")
    return value


def calibrate(video_path, board: dict, options: dict | None = None) -> dict:
    """The camera file document (intrinsics, 5 distortion coefficients, and ``calibration``: RMS
    reprojection error in px, views used, the board) from a checkerboard video."""
    import cv2

    options = dict(options or {})
    for key in options:
        if key not in OPTIONS:
            raise TrackInputError("<options>", f"$.{key}", f"unknown option; expected one of {', '.join(sorted(OPTIONS))}")
    cols, rows, square = _board(board)
    max_views = _positive_int(options, "max_views", MAX_VIEWS)
    step = _positive_int(options, "step", None)
    if step is None:
        declared = video_io.info(video_path).frames or 0
        step = max(1, declared // (4 * max_views)) if declared else 1
    grid = np.zeros((rows * cols, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    views, frames_seen, examined, size = [], [], 0, None
    for f in video_io.frames(video_path):
        size = (f.gray.shape[1], f.gray.shape[0])
        if f.index % step:
            continue
        examined += 1
        found, corners = cv2.findChessboardCorners(f.gray, (cols, rows), flags=flags)
        if not found:
            continue
        corners = cv2.cornerSubPix(np.ascontiguousarray(f.gray), corners, (5, 5), (-1, -1), criteria)
        views.append(corners)
        frames_seen.append(f.index)
    if len(views) < MIN_VIEWS:
        raise TrackInputError(
            video_path,
            "",
            f"the {cols}x{rows} board was found in {len(views)} of {examined} frames examined; expected at least {MIN_VIEWS} "
            "(inner_corners counts the corners where four squares meet: squares minus one along each side)",
        )
    keep = np.unique(np.linspace(0, len(views) - 1, min(max_views, len(views))).round().astype(int))
    rms, K, dist, _, _ = cv2.calibrateCamera([grid] * len(keep), [views[i] for i in keep], size, None, None)
    return camera_dict(
        size[0],
        size[1],
        K,
        np.asarray(dist).reshape(-1)[:5],
        calibration={
            "rms_px": float(rms),
            "views": int(len(keep)),
            "frames": [int(frames_seen[i]) for i in keep],
            "board": {"inner_corners": [cols, rows], "square_m": square},
            "video": Path(video_path).name,
        },
    )


def calibrate_request(request: dict) -> dict:
    """The JSON call: calibrates from ``request["video"]`` and ``board``; writes the camera file to ``out``
    when given. Returns ``{"camera": document, "file"?}``."""
    for key in ("video", "board"):
        if key not in request:
            raise TrackInputError("<request>", f"$.{key}", "missing field")
    camera = calibrate(request["video"], request["board"], request.get("options"))
    out = {"camera": camera}
    if request.get("out"):
        path = Path(request["out"])
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(camera, indent=2) + "\n")
        tmp.replace(path)
        out["file"] = str(path)
    return out
