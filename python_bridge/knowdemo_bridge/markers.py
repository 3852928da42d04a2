"""The tracker's input files: the marker file (which fiducial sits where on which object) and the camera file
(intrinsics, distortion, optional pose in the task's world), read and validated; marker images to print.

Marker file (``MARKERS.json``, format ``knowdemo.markers/1``)::

    {
      "format": "knowdemo.markers/1",
      "dictionary": "DICT_4X4_50",
      "objects": [
        {"object": "box", "extent_m": [0.12, 0.09, 0.06]},
        {"object": "cabinet", "part": "drawer", "track": "drawer", "extent_m": [0.36, 0.35, 0.12]}
      ],
      "markers": [
        {"id": 3, "object": "box", "size_m": 0.06, "object_from_marker": {"xyz": [0, 0, 0.03], "rpy": [0, 0, 0]}},
        {"id": 7, "dictionary": "DICT_APRILTAG_36h11", "object": "cabinet", "part": "drawer", "size_m": 0.05,
         "object_from_marker": {"xyz": [0.18, 0, 0], "rpy": [0, 1.5707963, 0]}}
      ]
    }

- ``dictionary``: the default dictionary of the markers that name none; an OpenCV predefined dictionary name
  (``DICT_4X4_50`` ... ``DICT_7X7_1000``, ``DICT_ARUCO_ORIGINAL``, ``DICT_ARUCO_MIP_36h12``,
  ``DICT_APRILTAG_16h5``, ``DICT_APRILTAG_25h9``, ``DICT_APRILTAG_36h10``, ``DICT_APRILTAG_36h11``; case of the
  suffix ignored).
- ``objects[]``: one pose track each: ``object`` (the knowledge's object id), optional ``part`` (a rigid part
  of it, e.g. a drawer), optional ``track`` (the track id and file name; default the part's name, else the
  object's), ``extent_m`` (the object's bounding-box edge lengths in its own frame, m; copied into the track).
- ``markers[]``: ``id`` (the marker's id in its dictionary), optional ``dictionary``, ``object`` and optional
  ``part`` (an entry of ``objects``), ``size_m`` (edge of the black square, outer border included, m) and
  ``object_from_marker`` (the marker's pose in the object frame: ``xyz`` in m, ``rpy`` in rad, Drake's
  roll-pitch-yaw, R = Rz(yaw) Ry(pitch) Rx(roll); ``rpy`` defaults to zeros). The marker frame has its origin
  at the marker's centre, x to the right and y up as the marker image is printed, z out of the printed face.
  Several markers on one object are fused into one pose per frame.

Camera file (``CAMERA.json``, format ``knowdemo.camera/1``; ``calibrate.calibrate`` writes one)::

    {
      "format": "knowdemo.camera/1",
      "intrinsics": {"width": 1280, "height": 720, "fx": 910.0, "fy": 910.0, "cx": 640.0, "cy": 360.0},
      "distortion": [0.0, 0.0, 0.0, 0.0, 0.0],
      "world_from_camera": {"xyz": [0.0, -0.6, 0.6], "rpy": [-2.3562, 0.0, 0.0]}
    }

- ``intrinsics``: image size (px) and pinhole parameters (px) of the video's frames.
- ``distortion``: optional OpenCV coefficients ``[k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]]]``
  (0, 4, 5, 8, 12 or 14 numbers; default none).
- ``world_from_camera``: optional camera pose in the task's world frame (camera frame: x right, y down, z
  forward); with it, tracks are written in the world frame.
- ``name``, ``calibration``: informative.

Every problem raises :class:`TrackInputError` (a ``ValueError``) reading ``FILE: FIELD: what is wrong;
what was expected``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MARKERS_FORMAT = "knowdemo.markers/1"
CAMERA_FORMAT = "knowdemo.camera/1"

#: Lengths of an OpenCV distortion vector.
DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)


class TrackInputError(ValueError):
    """Bad input of the tracker (a marker file, a camera file, a video, options): ``file``, the JSON path
    ``field`` (empty when the whole file is at fault) and what is wrong."""

    def __init__(self, file, field: str, message: str):
        self.file = str(file)
        self.field = field
        self.message = message
        super().__init__(f"{self.file}: {field}: {message}" if field else f"{self.file}: {message}")


# ---------------------------------------------------------------------------------------------------------
# poses


def rpy_matrix(rpy) -> np.ndarray:
    """The rotation of Drake's RollPitchYaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_rpy(R: np.ndarray) -> list[float]:
    """Roll-pitch-yaw of a rotation matrix (inverse of :func:`rpy_matrix`, pitch in [-pi/2, pi/2])."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
    yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    return [roll, pitch, yaw]


def pose_matrix(xyz, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The 4x4 homogeneous transform of a translation and roll-pitch-yaw."""
    X = np.eye(4)
    X[:3, :3] = rpy_matrix(rpy)
    X[:3, 3] = np.asarray(xyz, dtype=float)
    return X


def pose_dict(X: np.ndarray) -> dict:
    """``{"xyz", "rpy"}`` of a 4x4 transform (the form the marker and camera files use)."""
    return {"xyz": [float(v) for v in X[:3, 3]], "rpy": matrix_rpy(X[:3, :3])}


def invert(X: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = X[:3, :3].T
    out[:3, 3] = -X[:3, :3].T @ X[:3, 3]
    return out


# ---------------------------------------------------------------------------------------------------------
# dictionaries


def dictionary_names() -> list[str]:
    """The predefined OpenCV marker dictionaries (ArUco and AprilTag) by their canonical names (the tag-family
    spelling OpenCV's docs use, e.g. ``DICT_APRILTAG_36h11``)."""
    import cv2

    out: dict = {}
    for n in dir(cv2.aruco):
        if n.startswith("DICT_") and (n.upper() not in out or any(c.islower() for c in n)):
            out[n.upper()] = n
    return sorted(out.values())


def dictionary(name: str):
    """The OpenCV predefined dictionary of a name (the suffix's case is ignored); KeyError if unknown."""
    import cv2

    for n in dictionary_names():
        if n.upper() == str(name).upper():
            return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, n))
    raise KeyError(name)


def canonical_dictionary(name: str) -> str:
    for n in dictionary_names():
        if n.upper() == str(name).upper():
            return n
    raise KeyError(name)


def marker_image(dictionary_name: str, marker_id: int, px_per_cell: int = 40, margin_cells: int = 1) -> np.ndarray:
    """A marker as an (H, W) uint8 image: the black square (``size_m`` of the marker file spans it) inside a
    white quiet zone ``margin_cells`` cells wide; print it at scale so the black square measures ``size_m``."""
    import cv2

    d = dictionary(dictionary_name)
    cells = d.markerSize + 2
    inner = cv2.aruco.generateImageMarker(d, int(marker_id), cells * px_per_cell, borderBits=1)
    m = margin_cells * px_per_cell
    out = np.full((inner.shape[0] + 2 * m, inner.shape[1] + 2 * m), 255, np.uint8)
    out[m : m + inner.shape[0], m : m + inner.shape[1]] = inner
    return out


# ---------------------------------------------------------------------------------------------------------
# the marker file


@dataclass(frozen=True)
class TrackSpec:
    """One pose track to produce: the object (and part) that markers sit on."""

    track: str
    object: str
    part: str | None
    extent_m: tuple


@dataclass(frozen=True)
class MarkerSpec:
    """One physical marker: its dictionary, id, edge (m), track, and marker pose in the object frame."""

    dictionary: str
    id: int
    size_m: float
    track: str
    object_from_marker: np.ndarray  # 4x4

    def corners_in_object(self) -> np.ndarray:
        """The marker's four corners (OpenCV order: top-left, top-right, bottom-right, bottom-left as
        printed) in the object frame, (4, 3)."""
        h = self.size_m / 2
        local = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
        X = self.object_from_marker
        return local @ X[:3, :3].T + X[:3, 3]


@dataclass(frozen=True)
class MarkerSet:
    file: str
    tracks: tuple  # TrackSpec, in file order
    markers: tuple  # MarkerSpec

    def dictionaries(self) -> list[str]:
        """The dictionaries the markers use, first use first."""
        out = []
        for m in self.markers:
            if m.dictionary not in out:
                out.append(m.dictionary)
        return out

    def markers_of(self, track: str) -> list[MarkerSpec]:
        return [m for m in self.markers if m.track == track]


class Reader:
    """Typed access to a parsed JSON document with errors naming the file and the JSON path."""

    def __init__(self, file):
        self.file = str(file)

    def fail(self, path: str, message: str):
        raise TrackInputError(self.file, path, message)

    def obj(self, value, path: str, required: set, optional: set = frozenset()) -> dict:
        if not isinstance(value, dict):
            self.fail(path, f"expected an object, found {_kind(value)}")
        for key in sorted(required):
            if key not in value:
                self.fail(f"{path}.{key}", "missing field")
        for key in value:
            if key not in required and key not in optional:
                allowed = ", ".join(f"`{k}`" for k in sorted(required | set(optional)))
                self.fail(f"{path}.{key}", f"unknown field; expected one of {allowed}")
        return value

    def string(self, value, path: str) -> str:
        if not isinstance(value, str) or not value:
            self.fail(path, f"expected a non-empty string, found {_kind(value)}")
        return value

    def number(self, value, path: str, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(path, f"expected a finite number, found {_kind(value)}")
        if positive and value <= 0:
            self.fail(path, f"must be positive, found {value}")
        return float(value)

    def vector(self, value, path: str, n: int, positive: bool = False) -> list[float]:
        if not isinstance(value, list) or len(value) != n:
            self.fail(path, f"expected a list of {n} numbers, found {_kind(value)}")
        return [self.number(v, f"{path}[{i}]", positive) for i, v in enumerate(value)]

    def array(self, value, path: str) -> list:
        if not isinstance(value, list):
            self.fail(path, f"expected a list, found {_kind(value)}")
        return value

    def pose(self, value, path: str) -> np.ndarray:
        p = self.obj(value, path, {"xyz"}, {"rpy"})
        return pose_matrix(self.vector(p["xyz"], f"{path}.xyz", 3), self.vector(p.get("rpy", [0.0, 0.0, 0.0]), f"{path}.rpy", 3))

    def format(self, doc: dict, expected: str) -> None:
        found = doc.get("format")
        if found != expected:
            self.fail("$.format", f"unsupported format {json.dumps(found)}; expected {json.dumps(expected)}")

    def dictionary(self, value, path: str) -> str:
        name = self.string(value, path)
        try:
            return canonical_dictionary(name)
        except KeyError:
            self.fail(path, f"unknown marker dictionary {json.dumps(name)}; expected one of {', '.join(dictionary_names())}")


def _kind(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {json.dumps(value)}"
    if isinstance(value, (int, float)):
        return f"number {value}"
    if isinstance(value, str):
        return f"string {json.dumps(value)}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return "an object"


def _read_json(path) -> tuple[str, object]:
    """(file name, parsed document) of a path, or of an already parsed dict (file name ``<request>``)."""
    if isinstance(path, dict):
        return "<request>", path
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise TrackInputError(path, "", f"cannot read the file: {e.strerror or e}") from None
    try:
        return str(path), json.loads(text)
    except json.JSONDecodeError as e:
        raise TrackInputError(f"{path}:{e.lineno}:{e.colno}", "", f"not valid JSON: {e.msg}") from None


def load_markers(source, known_objects: dict | None = None) -> MarkerSet:
    """Reads and validates a marker file (a path, or the parsed document). ``known_objects`` (object id ->
    its part names), when given, is what the task knows: an object or part outside it is an error."""
    file, doc = _read_json(source)
    r = Reader(file)
    doc = r.obj(doc, "$", {"format", "objects", "markers"}, {"dictionary", "description"})
    r.format(doc, MARKERS_FORMAT)
    default_dict = r.dictionary(doc["dictionary"], "$.dictionary") if "dictionary" in doc else None

    tracks: list[TrackSpec] = []
    by_key: dict = {}
    for i, o in enumerate(r.array(doc["objects"], "$.objects")):
        path = f"$.objects[{i}]"
        o = r.obj(o, path, {"object", "extent_m"}, {"part", "track"})
        obj = r.string(o["object"], f"{path}.object")
        part = r.string(o["part"], f"{path}.part") if o.get("part") is not None else None
        if known_objects is not None:
            if obj not in known_objects:
                r.fail(f"{path}.object", f"unknown object {json.dumps(obj)}; expected one of {_listing(known_objects)}")
            if part is not None and part not in known_objects[obj]:
                r.fail(f"{path}.part", f"object {json.dumps(obj)} has no part {json.dumps(part)}; expected one of {_listing(known_objects[obj])}")
        track = r.string(o["track"], f"{path}.track") if "track" in o else (part or obj)
        if any(t.track == track for t in tracks):
            r.fail(f"{path}.track", f"duplicate track id {json.dumps(track)} (give the entry a distinct `track`)")
        if (obj, part) in by_key:
            r.fail(path, f"{obj}{'.' + part if part else ''} is listed twice")
        extent = tuple(r.vector(o["extent_m"], f"{path}.extent_m", 3, positive=True))
        spec = TrackSpec(track, obj, part, extent)
        tracks.append(spec)
        by_key[(obj, part)] = spec
    if not tracks:
        r.fail("$.objects", "no object to track; expected at least one")

    markers: list[MarkerSpec] = []
    for i, m in enumerate(r.array(doc["markers"], "$.markers")):
        path = f"$.markers[{i}]"
        m = r.obj(m, path, {"id", "object", "size_m", "object_from_marker"}, {"dictionary", "part", "note"})
        if "dictionary" in m:
            dname = r.dictionary(m["dictionary"], f"{path}.dictionary")
        elif default_dict is not None:
            dname = default_dict
        else:
            r.fail(f"{path}.dictionary", "missing field (and the file names no default `dictionary`)")
        mid = m["id"]
        size = dictionary(dname).bytesList.shape[0]
        if isinstance(mid, bool) or not isinstance(mid, int) or not 0 <= mid < size:
            r.fail(f"{path}.id", f"bad marker id {json.dumps(mid)}; expected an integer in 0..{size - 1} ({dname} has {size} markers)")
        obj = r.string(m["object"], f"{path}.object")
        part = r.string(m["part"], f"{path}.part") if m.get("part") is not None else None
        spec = by_key.get((obj, part))
        if spec is None:
            declared = sorted(f"{o}.{p}" if p else o for o, p in by_key)
            name = f"{obj}.{part}" if part else obj
            what = "object" if not any(o == obj for o, _ in by_key) else "object part"
            r.fail(f"{path}.{'part' if what == 'object part' else 'object'}", f"unknown {what} {json.dumps(name)}; expected one of {', '.join(declared)} (declared in $.objects)")
        if any(x.dictionary == dname and x.id == mid for x in markers):
            r.fail(f"{path}.id", f"marker {mid} of {dname} is listed twice; a marker id can sit in one place only")
        markers.append(
            MarkerSpec(dname, mid, r.number(m["size_m"], f"{path}.size_m", positive=True), spec.track, r.pose(m["object_from_marker"], f"{path}.object_from_marker"))
        )
    for i, t in enumerate(tracks):
        if not any(m.track == t.track for m in markers):
            r.fail(f"$.objects[{i}]", f"no marker sits on {t.object}{'.' + t.part if t.part else ''}; expected at least one in $.markers")
    return MarkerSet(file, tuple(tracks), tuple(markers))


def _listing(values) -> str:
    values = sorted(values)
    return ", ".join(json.dumps(v) for v in values) if values else "(none)"


# ---------------------------------------------------------------------------------------------------------
# the camera file


@dataclass(frozen=True)
class Camera:
    file: str
    width: int
    height: int
    K: np.ndarray  # 3x3
    distortion: np.ndarray  # (n,)
    world_from_camera: np.ndarray | None  # 4x4


def load_camera(source) -> Camera:
    """Reads and validates a camera file (a path, or the parsed document)."""
    file, doc = _read_json(source)
    r = Reader(file)
    doc = r.obj(doc, "$", {"format", "intrinsics"}, {"distortion", "world_from_camera", "name", "calibration"})
    r.format(doc, CAMERA_FORMAT)
    intr = r.obj(doc["intrinsics"], "$.intrinsics", {"width", "height", "fx", "fy", "cx", "cy"})
    size = {}
    for key in ("width", "height"):
        v = intr[key]
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            r.fail(f"$.intrinsics.{key}", f"expected a positive integer (pixels), found {_kind(v)}")
        size[key] = v
    fx, fy = (r.number(intr[k], f"$.intrinsics.{k}", positive=True) for k in ("fx", "fy"))
    cx, cy = (r.number(intr[k], f"$.intrinsics.{k}") for k in ("cx", "cy"))
    dist = doc.get("distortion", [])
    if not isinstance(dist, list) or len(dist) not in DISTORTION_LENGTHS:
        r.fail("$.distortion", f"expected a list of {', '.join(map(str, DISTORTION_LENGTHS))} numbers (OpenCV order k1, k2, p1, p2, k3, ...), found {_kind(dist)}")
    dist = [r.number(v, f"$.distortion[{i}]") for i, v in enumerate(dist)]
    X = r.pose(doc["world_from_camera"], "$.world_from_camera") if "world_from_camera" in doc else None
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return Camera(file, size["width"], size["height"], K, np.asarray(dist, dtype=float), X)


def camera_dict(width: int, height: int, K, distortion=(), world_from_camera=None, **extra) -> dict:
    """A camera file's document."""
    K = np.asarray(K, dtype=float)
    out = {
        "format": CAMERA_FORMAT,
        "intrinsics": {
            "width": int(width),
            "height": int(height),
            "fx": float(K[0, 0]),
            "fy": float(K[1, 1]),
            "cx": float(K[0, 2]),
            "cy": float(K[1, 2]),
        },
        "distortion": [float(v) for v in np.asarray(distortion, dtype=float).reshape(-1)],
    }
    if world_from_camera is not None:
        out["world_from_camera"] = pose_dict(np.asarray(world_from_camera, dtype=float))
    out.update(extra)
    return out
