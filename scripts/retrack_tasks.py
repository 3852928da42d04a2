"""The body of scripts/retrack-tasks (see there)."""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python_bridge"))

from knowdemo_bridge import marker_video  # noqa: E402
from knowdemo_bridge.markers import MARKERS_FORMAT, pose_dict  # noqa: E402
from knowdemo_bridge.track import quaternion_matrix, rotation_angle  # noqa: E402

TASKS = ["drawer_storage", "two_fruit_placement", "close_microwave", "cup_in_drawer", "cup_to_cabinet"]
#: The rendered videos' size, pixels (4:3, so that every bundled track stays in view).
WIDTH, HEIGHT = 1280, 960
#: The render camera's focal length, pixels (a 77-degree horizontal field of view).
FOCAL_PX = 800.0
#: Edge of each track's printed marker (its black square), metres.
MARKER_M = 0.1
DICTIONARY = "DICT_4X4_50"
#: Where the videos and the task copies go: the copies in OUT/tasks/<task>, with OUT/assets and OUT/prepared
#: linking to models/, so that their (unchanged) scene files' relative asset paths resolve.
OUT = ROOT / "target" / "retrack"
TASKS_OUT = OUT / "tasks"


def knowdemo(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / "target" / "release" / "knowdemo"), *args], capture_output=True, text=True, cwd=ROOT)


def run_ok(*args: str) -> str:
    r = knowdemo(*args)
    if r.returncode != 0:
        sys.exit(f"knowdemo {' '.join(args)} failed ({r.returncode}):\n{r.stdout}{r.stderr}")
    return r.stdout


def pose(sample: dict) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = quaternion_matrix(sample["quaternion_wxyz"])
    X[:3, 3] = sample["translation"]
    return X


def marker_pose(camera_from_object: list) -> np.ndarray:
    """object_from_marker: a marker at the object's origin whose face (+z) points, in the object's frame, along
    the mean direction towards the camera over the track, its top edge towards the camera's up at the start."""
    towards = np.mean([X[:3, :3].T @ np.array([0.0, 0.0, -1.0]) for X in camera_from_object], axis=0)
    z = towards / np.linalg.norm(towards)
    up = camera_from_object[0][:3, :3].T @ np.array([0.0, -1.0, 0.0])
    y = up - (up @ z) * z
    y /= np.linalg.norm(y)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    return X


def render(track: dict, folder: Path) -> None:
    """Renders the track's object as one marker moved along the track's poses (the render camera at the track's
    camera frame), encoded at the track's own rate, with camera.json and markers.json beside it."""
    samples = track["samples"]
    fps = (len(samples) - 1) / (samples[-1]["t_s"] - samples[0]["t_s"])
    poses = [pose(s) for s in samples]
    X_OM = marker_pose(poses)
    body = marker_video.Body(track["id"], [], [marker_video.Plate(DICTIONARY, 0, MARKER_M, X_OM)])
    cam = {"width": WIDTH, "height": HEIGHT, "fx": FOCAL_PX, "fy": FOCAL_PX, "cx": WIDTH / 2, "cy": HEIGHT / 2, "world_from_camera": np.eye(4)}

    def at(t: float) -> dict:
        k = min(len(poses) - 1, max(0, round((t - samples[0]["t_s"]) * fps)))
        return {track["id"]: poses[k]}

    folder.mkdir(parents=True, exist_ok=True)
    marker_video.render_video(folder / "video.mp4", [body], at, cam, fps, len(samples))
    camera_doc = marker_video.opencv_camera({k: v for k, v in cam.items() if k != "world_from_camera"}, name="retrack camera")
    obj = {"object": track["object"], "extent_m": track["extent_m"]}
    marker = {"id": 0, "object": track["object"], "size_m": MARKER_M, "object_from_marker": pose_dict(X_OM)}
    if track.get("part"):
        obj["part"] = marker["part"] = track["part"]
    markers_doc = {"format": MARKERS_FORMAT, "dictionary": DICTIONARY, "objects": [obj], "markers": [marker]}
    (folder / "camera.json").write_text(json.dumps(camera_doc, indent=2) + "\n")
    (folder / "markers.json").write_text(json.dumps(markers_doc, indent=2) + "\n")


def compare(made: dict, tracked: dict) -> dict:
    """Position (mm) and rotation (deg) errors of the tracked samples against the hand-made ones at the same
    times; frames without a pose."""
    by_time = {round(s["t_s"], 4): pose(s) for s in made["samples"]}
    pos, rot = [], []
    for s in tracked["samples"]:
        X = by_time[round(s["t_s"], 4)]
        Y = pose(s)
        pos.append(1000.0 * float(np.linalg.norm(Y[:3, 3] - X[:3, 3])))
        rot.append(math.degrees(rotation_angle(X[:3, :3], Y[:3, :3])))
    return {
        "samples": f"{len(tracked['samples'])}/{len(made['samples'])}",
        "median_mm": float(np.median(pos)),
        "max_mm": float(np.max(pos)),
        "median_deg": float(np.median(rot)),
        "max_deg": float(np.max(rot)),
        "gaps": len(tracked.get("gaps", [])),
    }


def retrack(task: str) -> list[dict]:
    source = ROOT / "models" / "tasks" / task
    for link in ("assets", "prepared"):
        if not (OUT / link).exists():
            OUT.mkdir(parents=True, exist_ok=True)
            (OUT / link).symlink_to(ROOT / "models" / link)
    copy = TASKS_OUT / task
    shutil.rmtree(copy, ignore_errors=True)
    (copy / "motion").mkdir(parents=True)
    background = json.loads((source / "scene.json").read_text()).get("camera", {}).get("background")
    for f in ("knowledge.json", "scene.json") + ((background,) if background else ()):
        shutil.copy(source / f, copy / f)
    rows = []
    for made_file in sorted((source / "motion").glob("*.json")):
        text = made_file.read_text()
        made = json.loads(text)
        folder = OUT / "videos" / task / made["id"]
        # a video is rendered again only when its track or the rendering changed
        stamp = hashlib.sha256(f"{text}{WIDTH}x{HEIGHT} {FOCAL_PX} {MARKER_M} {DICTIONARY}".encode()).hexdigest()
        start = time.perf_counter()
        if not ((folder / "stamp").is_file() and (folder / "stamp").read_text() == stamp):
            render(made, folder)
            (folder / "stamp").write_text(stamp)
        rendered = time.perf_counter() - start
        start = time.perf_counter()
        run_ok(
            "track", str(folder / "video.mp4"), "--camera", str(folder / "camera.json"), "--markers", str(folder / "markers.json"),
            "--out", str(copy / "motion"),
        )  # fmt: skip
        tracked_s = time.perf_counter() - start
        tracked = json.loads((copy / "motion" / made_file.name).read_text())
        row = {"task": task, "track": made["id"], **compare(made, tracked), "render_s": rendered, "track_s": tracked_s}
        rows.append(row)
        print(
            f"{task:<20} {made['id']:<10} {row['samples']:>8} {row['median_mm']:7.2f} {row['max_mm']:7.2f} "
            f"{row['median_deg']:7.3f} {row['max_deg']:7.3f} {row['gaps']:4d} {rendered:7.1f} {tracked_s:6.1f}",
            flush=True,
        )
    run_ok("check", str(copy))
    return rows


def study(name: str, budget: int) -> None:
    """Runs `knowdemo study NAME` on the bundled tasks and on the re-tracked copies (the two at once, one
    simulation each) and compares the tables."""
    runs = {}
    start = time.perf_counter()
    for label, tasks in (("hand-made", ROOT / "models" / "tasks"), ("re-tracked", TASKS_OUT)):
        out = OUT / f"study_{name}_{label}"
        if name == "modes":
            args = ["study", "modes", "--tasks", str(tasks), "--out", str(out), "--budget", str(budget), "--seed", "0", "--jobs", "1"]
        else:
            args = ["study", "grasp", "--tasks", str(tasks), "--out", str(out), "--candidates", str(budget), "--seed", "0"]
        log = (OUT / f"study_{name}_{label}.log").open("w")
        process = subprocess.Popen([str(ROOT / "target" / "release" / "knowdemo"), *args], stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
        runs[label] = (process, out / f"{name if name == 'modes' else 'grasp'}.csv", log)
    results = {}
    for label, (process, table, log) in runs.items():
        code = process.wait()
        log.close()
        if code != 0:
            sys.exit(f"study {name} on the {label} tracks failed ({code}); see {log.name}")
        with table.open() as f:
            results[label] = list(csv.DictReader(f))
        print(f"study {name} on the {label} tracks: {table}", flush=True)
        for r in results[label]:
            print("  " + ",".join(r.values()), flush=True)
    same = results["hand-made"] == results["re-tracked"]
    print(f"study {name} ({time.perf_counter() - start:.0f} s): the two tables are {'the same' if same else 'DIFFERENT'}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tasks", nargs="*", default=TASKS)
    ap.add_argument("--study", choices=["modes", "grasp"], action="append", default=[])
    ap.add_argument("--budget", type=int, help="study modes: attempts (default 8); study grasp: candidates (default 50)")
    ap.add_argument("--reuse", action="store_true", help="run only the studies, on the copies an earlier run wrote")
    args = ap.parse_args()
    if args.reuse:
        for name in args.study:
            study(name, args.budget or (8 if name == "modes" else 50))
        return
    print(f"{'task':<20} {'track':<10} {'samples':>8} {'med mm':>7} {'max mm':>7} {'med deg':>7} {'max deg':>7} {'gaps':>4} {'render s':>7} {'track s':>6}")
    rows = [row for task in args.tasks for row in retrack(task)]
    (OUT / "retrack.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(f"re-tracked {len(rows)} tracks of {len(args.tasks)} tasks into {TASKS_OUT} (each passes knowdemo check)")
    for name in args.study:
        study(name, args.budget or (8 if name == "modes" else 50))


if __name__ == "__main__":
    main()
