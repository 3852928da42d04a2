"""Marker-based 6-D pose tracking of objects (and rigid parts) in a video file, written as pose tracks
(``knowdemo.pose_track/1``, docs/knowledge-format.md).

Per frame (decoded with PyAV; its time is the frame's pts x time_base), fiducial markers (ArUco or AprilTag,
the dictionaries the marker file names, cut down to the ids it lists) are detected with OpenCV's
``ArucoDetector``; their corners are refined by straight lines fitted to the four outer edges
(:func:`refine_corners`, lens distortion removed), and each marker's pose ``camera_from_marker`` comes from
its four corners with ``solvePnP(..., SOLVEPNP_IPPE_SQUARE)`` (both solutions of the planar ambiguity are
kept). An object's pose
is ``camera_from_marker * (object_from_marker)^-1``: with one marker seen, the IPPE solution with the lower
reprojection error, or, when both fit within :data:`AMBIGUITY_PX`, the one closer in rotation to the
object's pose in the previous frame; with several markers seen, the candidate (of every marker's solutions)
that best reprojects all their corners, refined by Levenberg-Marquardt over all of them (a joint PnP). A pose
whose RMS reprojection error exceeds ``max_reprojection_px`` is dropped. Poses are converted to the task's
world frame when the camera file gives ``world_from_camera``.

A track holds one sample per frame in which its object was seen, each with ``reprojection_px`` (the RMS
corner reprojection error of the measured pose, px), and ``gaps``: the runs of frames without a pose (no
sample is ever invented for them). Smoothing runs only when asked (``smoothing_window``), within each run of
consecutive samples, and is recorded in the track's ``tracker`` field.

Entry points: :func:`track_video` (the tracks as documents), :func:`write_tracks` (one file per track),
:func:`track` (the JSON call for Rust: ``{"video", "camera", "markers", "out"?, "options"?}``). The marker
and camera file formats are documented in :mod:`knowdemo_bridge.markers`; every input problem raises
:class:`knowdemo_bridge.markers.TrackInputError` (a ``ValueError``), and :class:`TrackingError` (also a
``ValueError``) reports a declared object that is never seen.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import video as video_io
from .markers import Camera, MarkerSet, TrackInputError, invert, load_camera, load_markers

TRACK_FORMAT = "knowdemo.pose_track/1"

#: Default largest RMS corner reprojection error (px) of a pose that is kept; larger ones become gaps.
MAX_REPROJECTION_PX = 2.0

#: Two IPPE solutions whose RMS reprojection errors differ by less than this (px) are both plausible; the one
#: closer to the previous frame's rotation is taken.
AMBIGUITY_PX = 0.5

#: The previous pose disambiguates only if it is at most this many frames old.
AMBIGUITY_MEMORY_FRAMES = 5

OPTIONS = {
    "max_reprojection_px": "largest RMS reprojection error (px) of a kept pose",
    "smoothing_window": "odd number of samples of a centred moving average (1 = no smoothing)",
    "frame": "`camera` or `world` (default: world when the camera file gives world_from_camera)",
    "decode_threads": "FFmpeg decoding threads (0 = its choice)",
    "known_objects": "object id -> part names the task knows; others are errors",
    "allow_missing": "leave out, instead of failing on, a declared object that is never seen",
}


class TrackingError(ValueError):
    """The video was read but a declared object was never seen (``track``, ``file`` the video)."""

    def __init__(self, file, track: str, message: str):
        self.file = str(file)
        self.track = track
        super().__init__(f"{self.file}: {message}")


@dataclass
class Options:
    max_reprojection_px: float = MAX_REPROJECTION_PX
    smoothing_window: int = 1
    frame: str | None = None
    decode_threads: int = 0
    known_objects: dict | None = None
    allow_missing: bool = False


def _options(options: dict | None) -> Options:
    out = Options()
    for key, value in (options or {}).items():
        path = f"$.{key}"
        if key not in OPTIONS:
            raise TrackInputError("<options>", path, f"unknown option; expected one of {', '.join(sorted(OPTIONS))}")
        if key == "max_reprojection_px":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise TrackInputError("<options>", path, f"expected a positive number of pixels, found {value!r}")
            value = float(value)
        elif key in ("smoothing_window", "decode_threads"):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0 or (key == "smoothing_window" and value % 2 == 0):
                what = "an odd positive integer" if key == "smoothing_window" else "a non-negative integer"
                raise TrackInputError("<options>", path, f"expected {what}, found {value!r}")
        elif key == "frame":
            if value not in ("camera", "world"):
                raise TrackInputError("<options>", path, f"expected \"camera\" or \"world\", found {value!r}")
        elif key == "known_objects":
            if not isinstance(value, dict) or not all(isinstance(v, (list, tuple, set)) for v in value.values()):
                raise TrackInputError("<options>", path, "expected an object: object id -> list of part names")
            value = {k: set(v) for k, v in value.items()}
        elif key == "allow_missing":
            value = bool(value)
        setattr(out, key, value)
    return out


# ---------------------------------------------------------------------------------------------------------
# geometry


def _rt_matrix(rvec, tvec) -> np.ndarray:
    import cv2

    X = np.eye(4)
    X[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3))[0]
    X[:3, 3] = np.asarray(tvec, dtype=float).reshape(3)
    return X


def _rvec_tvec(X: np.ndarray):
    import cv2

    return cv2.Rodrigues(X[:3, :3])[0], X[:3, 3].reshape(3, 1).copy()


def _rms_reprojection(points: np.ndarray, pixels: np.ndarray, X: np.ndarray, K: np.ndarray) -> float:
    """RMS distance (px) between undistorted pixels and the points projected by camera_from_object X."""
    import cv2

    rvec, tvec = _rvec_tvec(X)
    projected, _ = cv2.projectPoints(points, rvec, tvec, K, None)
    d = projected.reshape(-1, 2) - pixels.reshape(-1, 2)
    return float(math.sqrt(np.mean(np.sum(d * d, axis=1))))


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The angle (rad) of the rotation taking Ra to Rb."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def quaternion_wxyz(R: np.ndarray) -> np.ndarray:
    """The unit quaternion [w, x, y, z] of a rotation matrix (w >= 0)."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(R).as_quat(scalar_first=True)
    return q if q[0] >= 0 else -q


def quaternion_matrix(q) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.asarray(q, dtype=float), scalar_first=True).as_matrix()


#: Edge points are sampled between these fractions of a marker side (away from the corners).
EDGE_SPAN = (0.15, 0.85)

#: Edge points per marker side, and grey-level samples per profile across the edge.
EDGE_POINTS = 12
EDGE_PROFILE_SAMPLES = 17

#: Smallest grey-level contrast (0..255) across a marker edge for an edge point to count.
EDGE_MIN_CONTRAST = 20.0

#: A refined corner farther than this fraction of a code cell (and than 1.5 px) from the detector's is not
#: trusted (the detector's corners are kept).
EDGE_MAX_SHIFT_CELLS = 0.4


def undistorted(points: np.ndarray, camera: Camera) -> np.ndarray:
    """Pixel points (n, 2) with the lens distortion removed (same pinhole K)."""
    import cv2

    if not np.any(camera.distortion):
        return points
    return cv2.undistortPoints(points.reshape(-1, 1, 2), camera.K, camera.distortion, P=camera.K).reshape(-1, 2)


def refine_corners(gray: np.ndarray, corners: np.ndarray, cells: np.ndarray, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Markers' corners from straight lines fitted to their four outer edges, lens distortion removed.

    ``corners`` (n, 4, 2): the detector's corners (clockwise in the image); ``cells`` (n,): code cells plus
    the black border across each marker. Returns the refined corners (n, 4, 2) and which markers were refined
    (elsewhere the detector's corners, undistorted, are returned).

    Along each side (between :data:`EDGE_SPAN`), grey-level profiles across the edge (within half a code cell
    of the detector's side) give the edge's sub-pixel position where the profile rises through the mean of its
    darkest and brightest values; adjacent lines meet at the corners. This is unbiased for a symmetric blur,
    where corner-window refinement pulls the corners of a blurred black square inward by a few tenths of a
    pixel."""
    import cv2

    c = corners.astype(np.float64)  # (n, 4, 2)
    n = len(c)
    fallback = undistorted(c.reshape(-1, 2), camera).reshape(n, 4, 2)
    if n == 0:
        return fallback, np.zeros(0, bool)
    nxt = np.roll(c, -1, axis=1)
    side = np.linalg.norm(nxt - c, axis=2)  # (n, 4)
    half = np.clip(0.45 * side.mean(axis=1) / cells, 1.5, 6.0)  # (n,)
    steps = np.linspace(-1.0, 1.0, EDGE_PROFILE_SAMPLES)  # times half
    t = np.linspace(EDGE_SPAN[0], EDGE_SPAN[1], EDGE_POINTS)
    d = (nxt - c) / np.maximum(side, 1e-9)[..., None]
    normal = np.stack([d[..., 1], -d[..., 0]], axis=-1)  # outward for the clockwise (image) order
    base = c[:, :, None, :] + t[None, None, :, None] * (nxt - c)[:, :, None, :]  # (n, 4, p, 2)
    offsets = half[:, None] * steps[None, :]  # (n, m)
    grid = base[:, :, :, None, :] + offsets[:, None, None, :, None] * normal[:, :, None, None, :]  # (n, 4, p, m, 2)
    m = len(steps)
    gx = grid[..., 0].reshape(-1, m).astype(np.float32)
    gy = grid[..., 1].reshape(-1, m).astype(np.float32)
    profile = cv2.remap(gray, gx, gy, cv2.INTER_LINEAR).astype(np.float32).reshape(n, 4, EDGE_POINTS, m)
    lo, hi = profile.min(axis=3), profile.max(axis=3)
    level = (lo + hi) / 2
    above = profile >= level[..., None]
    rising = above[..., 1:] & ~above[..., :-1]  # dark inside, bright outside
    distance = np.where(rising, np.abs(np.arange(m - 1) + 0.5 - (m - 1) / 2), np.inf)
    k = distance.argmin(axis=3)
    ok = np.isfinite(distance.min(axis=3)) & (hi - lo > EDGE_MIN_CONTRAST)  # (n, 4, p)
    p0 = np.take_along_axis(profile, k[..., None], 3)[..., 0]
    p1 = np.take_along_axis(profile, k[..., None] + 1, 3)[..., 0]
    frac = (k + (level - p0) / np.maximum(p1 - p0, 1e-6)) / (m - 1) * 2 - 1  # in units of half
    edges = base + (frac * half[:, None, None])[..., None] * normal[:, :, None, :]
    edges = undistorted(edges.reshape(-1, 2), camera).reshape(edges.shape)
    # a weighted total-least-squares line per side: centroid and principal direction
    w = ok.astype(np.float64)
    count = w.sum(axis=2)  # (n, 4)
    mean = (edges * w[..., None]).sum(axis=2) / np.maximum(count, 1)[..., None]
    r = (edges - mean[:, :, None, :]) * w[..., None]
    sxx, syy, sxy = (r[..., 0] ** 2).sum(2), (r[..., 1] ** 2).sum(2), (r[..., 0] * r[..., 1]).sum(2)
    angle = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    u = np.stack([np.cos(angle), np.sin(angle)], axis=-1)  # (n, 4, 2)
    # corner i ends side i - 1 and starts side i: p + a u = q + b v
    p, uu = np.roll(mean, 1, axis=1), np.roll(u, 1, axis=1)
    q, v = mean, u
    det = uu[..., 0] * -v[..., 1] + v[..., 0] * uu[..., 1]
    rhs = q - p
    a = (rhs[..., 0] * -v[..., 1] + v[..., 0] * rhs[..., 1]) / np.where(np.abs(det) < 1e-6, np.nan, det)
    out = p + a[..., None] * uu
    good = (count >= 3).all(axis=1) & np.isfinite(out).all(axis=(1, 2))
    limit = np.maximum(1.5, EDGE_MAX_SHIFT_CELLS * side.mean(axis=1) / cells)
    good &= np.nan_to_num(np.linalg.norm(out - fallback, axis=2), nan=np.inf).max(axis=1) <= limit
    good &= side.min(axis=1) >= 4.0
    return np.where(good[:, None, None], out, fallback), good


# ---------------------------------------------------------------------------------------------------------
# per-frame estimation


@dataclass
class _Pose:
    camera_from_object: np.ndarray
    reprojection_px: float


@dataclass
class _TrackState:
    spec: object  # TrackSpec
    markers: dict  # (dictionary, id) -> MarkerSpec
    poses: dict = field(default_factory=dict)  # frame index -> _Pose
    last: tuple | None = None  # (frame index, camera_from_object)
    dropped: int = 0  # poses rejected by the reprojection bound


class _Estimator:
    """Detects the markers of a marker set in grey frames and estimates per-track poses."""

    def __init__(self, camera: Camera, markers: MarkerSet, opts: Options):
        import cv2

        from .markers import dictionary

        self.camera = camera
        self.opts = opts
        self.dict_names = markers.dictionaries()
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE  # refine_corners does it
        # Each dictionary is cut down to the listed markers (same bits, same error correction): identifying a
        # candidate square against a handful of codes instead of hundreds is most of the detection time.
        self.listed = []  # per detector dictionary: index in it -> MarkerSpec
        subsets = []
        for name in self.dict_names:
            full = dictionary(name)
            specs = [m for m in markers.markers if m.dictionary == name]
            subsets.append(cv2.aruco.Dictionary(full.bytesList[[m.id for m in specs]].copy(), full.markerSize, full.maxCorrectionBits))
            self.listed.append(specs)
        self.detector = cv2.aruco.ArucoDetector(subsets[0], params)
        self.detector.setDictionaries(subsets)
        self.states = {t.track: _TrackState(t, {(m.dictionary, m.id): m for m in markers.markers_of(t.track)}) for t in markers.tracks}
        self.cells = {n: dictionary(n).markerSize + 2 for n in self.dict_names}
        h = 0.5
        self.square = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])

    def detect(self, gray):
        """[(MarkerSpec, (4, 2) undistorted corners)] of the listed markers found in a grey image."""
        corners, ids, _, dict_idx = self.detector.detectMarkersMultiDict(gray)
        if ids is None:
            return []
        specs, raw = [], []
        for c, i, d in zip(corners, ids.reshape(-1), np.asarray(dict_idx).reshape(-1)):
            specs.append(self.listed[int(d)][int(i)])
            raw.append(c.reshape(4, 2))
        refined, _ = refine_corners(gray, np.array(raw), np.array([self.cells[s.dictionary] for s in specs], dtype=float), self.camera)
        # a marker seen twice in one frame (a reflection, a duplicate print) is ambiguous: neither is used
        twice = {id(s) for s in specs if sum(x is s for x in specs) > 1}
        return [(s, c) for s, c in zip(specs, refined) if id(s) not in twice]

    def _marker_solutions(self, spec, pixels) -> list:
        """camera_from_object candidates of one marker (the IPPE pair), with their RMS errors (px)."""
        import cv2

        square = self.square * spec.size_m
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(square, pixels, self.camera.K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        marker_from_object = invert(spec.object_from_marker)
        out = []
        for k in range(int(n)):
            camera_from_marker = _rt_matrix(rvecs[k], tvecs[k])
            out.append((camera_from_marker @ marker_from_object, _rms_reprojection(square, pixels, camera_from_marker, self.camera.K)))
        return out

    def frame(self, index: int, gray) -> None:
        found: dict = {}
        for spec, pixels in self.detect(gray):
            found.setdefault(spec.track, []).append((spec, pixels))
        for track, seen in found.items():
            state = self.states[track]
            pose = self._single(state, index, *seen[0]) if len(seen) == 1 else self._joint(seen)
            if pose is None:
                continue
            if pose.reprojection_px > self.opts.max_reprojection_px:
                state.dropped += 1
                continue
            state.poses[index] = pose
            state.last = (index, pose.camera_from_object)

    def _single(self, state: _TrackState, index: int, spec, pixels) -> _Pose | None:
        solutions = self._marker_solutions(spec, pixels)
        if not solutions:
            return None
        solutions.sort(key=lambda s: s[1])
        best = solutions[0]
        if state.last is not None and index - state.last[0] <= AMBIGUITY_MEMORY_FRAMES:
            plausible = [s for s in solutions if s[1] - best[1] < AMBIGUITY_PX]
            R_prev = state.last[1][:3, :3]
            best = min(plausible, key=lambda s: rotation_angle(R_prev, s[0][:3, :3]))
        return _Pose(best[0], best[1])

    def _joint(self, seen: list) -> _Pose | None:
        import cv2

        points = np.vstack([spec.corners_in_object() for spec, _ in seen])
        pixels = np.vstack([px for _, px in seen])
        candidates = [X for spec, px in seen for X, _ in self._marker_solutions(spec, px)]
        if not candidates:
            return None
        K = self.camera.K
        X0 = min(candidates, key=lambda X: _rms_reprojection(points, pixels, X, K))
        rvec, tvec = _rvec_tvec(X0)
        rvec, tvec = cv2.solvePnPRefineLM(points, pixels, K, None, rvec, tvec)
        X = _rt_matrix(rvec, tvec)
        return _Pose(X, _rms_reprojection(points, pixels, X, K))


# ---------------------------------------------------------------------------------------------------------
# tracks


def _spans(frames: list[int]) -> list[list[int]]:
    """Runs of consecutive frame indices."""
    out: list[list[int]] = []
    for f in frames:
        if out and f == out[-1][-1] + 1:
            out[-1].append(f)
        else:
            out.append([f])
    return out


def _smoothed(poses: dict, window: int) -> dict:
    """Centred moving average (translation mean, sign-aligned normalised quaternion mean) within each run of
    consecutive frames; the window shrinks at a run's ends."""
    half = window // 2
    out = {}
    for span in _spans(sorted(poses)):
        Xs = [poses[f].camera_from_object for f in span]
        qs = np.array([quaternion_wxyz(X[:3, :3]) for X in Xs])
        ts = np.array([X[:3, 3] for X in Xs])
        for k, f in enumerate(span):
            lo, hi = max(0, k - half), min(len(span), k + half + 1)
            q = qs[lo:hi] * np.sign(qs[lo:hi] @ qs[k])[:, None]
            q = q.mean(axis=0)
            X = np.eye(4)
            X[:3, :3] = quaternion_matrix(q / np.linalg.norm(q))
            X[:3, 3] = ts[lo:hi].mean(axis=0)
            out[f] = _Pose(X, poses[f].reprojection_px)
    return out


def _gaps(times: list[float], present: set) -> list[dict]:
    gaps = []
    start = None
    for i in range(len(times) + 1):
        missing = i < len(times) and i not in present
        if missing and start is None:
            start = i
        elif not missing and start is not None:
            gaps.append({"start_s": round(times[start], 6), "end_s": round(times[i - 1], 6), "start_frame": start, "end_frame": i - 1})
            start = None
    return gaps


def _tracker_note(state: _TrackState, opts: Options, video_name: str) -> str:
    import cv2

    dicts = sorted({m.dictionary for m in state.markers.values()})
    ids = ", ".join(str(m.id) for m in state.markers.values())
    fusion = "one marker" if len(state.markers) == 1 else "several markers fused by a joint PnP over their corners"
    smoothing = "none" if opts.smoothing_window <= 1 else f"centred moving average over {opts.smoothing_window} samples within runs of consecutive frames (reprojection_px is that of the measured pose)"
    return (
        f"knowdemo track: OpenCV {cv2.__version__} {'/'.join(dicts)} markers {ids} ({fusion}), edge-fitted corners, "
        f"solvePnP IPPE_SQUARE; poses with RMS reprojection error > {opts.max_reprojection_px:g} px dropped; "
        f"smoothing: {smoothing}; video {video_name}"
    )


#: Dictionaries searched, besides the marker file's, when a declared object is never seen (to name what the
#: video does show).
DIAGNOSTIC_DICTIONARIES = ("DICT_4X4_50", "DICT_5X5_50", "DICT_6X6_50", "DICT_7X7_50", "DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_36h11")

#: Frames of the video scanned for that diagnosis.
DIAGNOSTIC_FRAMES = 12


def _markers_in(video_path, dict_names: list) -> set:
    """(dictionary, id) of the markers found, with the full dictionaries, in evenly spaced frames."""
    import cv2

    from .markers import dictionary

    names = list(dict.fromkeys(list(dict_names) + list(DIAGNOSTIC_DICTIONARIES)))
    detector = cv2.aruco.ArucoDetector(dictionary(names[0]), cv2.aruco.DetectorParameters())
    detector.setDictionaries([dictionary(n) for n in names])
    images = [f.gray.copy() for f in video_io.frames(video_path)]
    found = set()
    for gray in images[:: max(1, len(images) // DIAGNOSTIC_FRAMES)]:
        _, ids, _, idx = detector.detectMarkersMultiDict(gray)
        if ids is not None:
            found |= {(names[int(d)], int(i)) for i, d in zip(ids.reshape(-1), np.asarray(idx).reshape(-1))}
    return found


def track_video(video_path, camera, markers, options: dict | None = None) -> dict:
    """The pose tracks of every object the marker file lists, as ``{track id: pose-track document}``.

    ``camera``, ``markers``: paths of the camera and marker files, parsed documents, or loaded
    :class:`Camera` / :class:`MarkerSet` (``known_objects`` checks only a file or document). ``options`` (all optional): see :data:`OPTIONS`.
    Raises :class:`TrackInputError` for bad input and :class:`TrackingError` for a declared object never
    seen (unless ``allow_missing``)."""
    opts = _options(options)
    cam = camera if isinstance(camera, Camera) else load_camera(camera)
    mset = markers if isinstance(markers, MarkerSet) else load_markers(markers, opts.known_objects)
    frame_kind = opts.frame or ("world" if cam.world_from_camera is not None else "camera")
    if frame_kind == "world" and cam.world_from_camera is None:
        raise TrackInputError(cam.file, "$.world_from_camera", "missing field (the `world` frame was asked for)")

    est = _Estimator(cam, mset, opts)
    times: list[float] = []
    for f in video_io.frames(video_path, threads=opts.decode_threads):
        if f.index == 0 and (f.gray.shape[1], f.gray.shape[0]) != (cam.width, cam.height):
            raise TrackInputError(
                cam.file, "$.intrinsics", f"the camera is {cam.width}x{cam.height} px but the video {video_path} is {f.gray.shape[1]}x{f.gray.shape[0]} px"
            )
        times.append(f.t_s)
        est.frame(f.index, f.gray)

    out = {}
    for track_id, state in est.states.items():
        if not state.poses:
            if opts.allow_missing:
                continue
            listed = ", ".join(f"{d} {i}" for d, i in state.markers)
            other = ", ".join(f"{d} {i}" for d, i in sorted(_markers_in(video_path, mset.dictionaries()) - set(state.markers))) or "none"
            raise TrackingError(
                video_path,
                track_id,
                f"track {track_id!r} ({state.spec.object}{'.' + state.spec.part if state.spec.part else ''}): none of its markers ({listed}) "
                f"was seen with a reprojection error <= {opts.max_reprojection_px:g} px in {len(times)} frames "
                f"({state.dropped} poses over the bound); markers in the video: {other}",
            )
        poses = _smoothed(state.poses, opts.smoothing_window) if opts.smoothing_window > 1 else state.poses
        samples = []
        previous_q = None
        for f in sorted(poses):
            X = poses[f].camera_from_object
            if frame_kind == "world":
                X = cam.world_from_camera @ X
            q = quaternion_wxyz(X[:3, :3])
            if previous_q is not None and float(q @ previous_q) < 0:
                q = -q  # keep the hemisphere of the previous sample
            previous_q = q
            samples.append(
                {
                    "t_s": round(times[f], 6),
                    "frame": f,
                    "translation": [round(float(v), 6) for v in X[:3, 3]],
                    "quaternion_wxyz": [round(float(v), 8) for v in q],
                    "reprojection_px": round(poses[f].reprojection_px, 4),
                }
            )
        doc = {"format": TRACK_FORMAT, "id": track_id, "object": state.spec.object}
        if state.spec.part is not None:
            doc["part"] = state.spec.part
        doc.update(
            {
                "frame": frame_kind,
                "tracker": _tracker_note(state, opts, Path(video_path).name),
                "extent_m": [float(v) for v in state.spec.extent_m],
                "samples": samples,
                "gaps": _gaps(times, set(poses)),
            }
        )
        out[track_id] = doc
    return out


def track_text(doc: dict) -> str:
    """A track document as text: header fields indented, one sample (and one gap) per line."""

    def line(x) -> str:
        return json.dumps(x, allow_nan=False, separators=(", ", ": "))

    head = {k: v for k, v in doc.items() if k not in ("samples", "gaps")}
    parts = [f"  {json.dumps(k)}: {line(v)}" for k, v in head.items()]
    parts.append('  "samples": [\n' + ",\n".join(f"    {line(s)}" for s in doc["samples"]) + "\n  ]")
    if "gaps" in doc:
        body = ",\n".join(f"    {line(g)}" for g in doc["gaps"])
        parts.append('  "gaps": [' + (f"\n{body}\n  ]" if body else "]"))
    return "{\n" + ",\n".join(parts) + "\n}\n"


def write_tracks(tracks: dict, out_dir) -> list[str]:
    """Writes ``<out_dir>/<track id>.json`` for each track (all or nothing: every file is written to a
    temporary name first); returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    staged = []
    try:
        for track_id, doc in tracks.items():
            final = out_dir / f"{track_id}.json"
            tmp = final.with_name(f".{final.name}.tmp")
            tmp.write_text(track_text(doc))
            staged.append((tmp, final))
    except BaseException:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, final in staged:
        tmp.replace(final)
    return [str(final) for _, final in staged]


def summary(tracks: dict) -> dict:
    """Per track: samples, gaps, frames without a pose, and the median and largest reprojection error (px)."""
    out = {}
    for track_id, doc in tracks.items():
        errors = [s["reprojection_px"] for s in doc["samples"]]
        out[track_id] = {
            "samples": len(doc["samples"]),
            "gaps": len(doc["gaps"]),
            "frames_without_pose": sum(g["end_frame"] - g["start_frame"] + 1 for g in doc["gaps"]),
            "median_reprojection_px": float(np.median(errors)),
            "max_reprojection_px": float(np.max(errors)),
        }
    return out


def track(request: dict) -> dict:
    """The JSON call: tracks ``request["video"]`` with ``camera`` and ``markers`` (paths or documents),
    ``options`` (see :data:`OPTIONS`); writes the track files to ``out`` when given. Returns ``{"files",
    "tracks": summary}``."""
    for key in ("video", "camera", "markers"):
        if key not in request:
            raise TrackInputError("<request>", f"$.{key}", "missing field")
    tracks = track_video(request["video"], request["camera"], request["markers"], request.get("options"))
    files = write_tracks(tracks, request["out"]) if request.get("out") else []
    return {"files": files, "tracks": summary(tracks)}
