"""The body of scripts/bench-track (see there)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python_bridge"))

#: The rendered demo is reused while this stamp matches (bump it when the demo scenario changes).
DEMO_STAMP = "marker-demo/1 1280x720 30fps 3s"


def demo_files() -> tuple[str, str, str]:
    from knowdemo_bridge import marker_video

    out = ROOT / "target" / "bench-track"
    stamp = out / "stamp"
    if not (stamp.is_file() and stamp.read_text() == DEMO_STAMP and (out / "demo.mp4").is_file()):
        print(f"rendering the 1280x720 marker demo into {out} (once) ...", flush=True)
        start = time.perf_counter()
        marker_video.demo(out, 1280, 720, 30.0, 3.0)
        stamp.write_text(DEMO_STAMP)
        print(f"  rendered in {time.perf_counter() - start:.1f} s", flush=True)
    return str(out / "demo.mp4"), str(out / "camera.json"), str(out / "markers.json")


def timed(fn) -> tuple[float, float, object]:
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--video")
    ap.add_argument("--camera")
    ap.add_argument("--markers")
    args = ap.parse_args()
    if args.video:
        if not (args.camera and args.markers):
            ap.error("--video needs --camera and --markers")
        video_path, camera, markers = args.video, args.camera, args.markers
    else:
        video_path, camera, markers = demo_files()

    cpu = sorted(os.sched_getaffinity(0))[0]
    os.sched_setaffinity(0, {cpu})
    import cv2

    cv2.setNumThreads(1)
    from knowdemo_bridge import track, video

    info = video.info(video_path)
    n = sum(1 for _ in video.frames(video_path, threads=1))  # also warms the caches and imports
    track.track_video(video_path, camera, markers, {"decode_threads": 1})
    decode = min((timed(lambda: sum(1 for _ in video.frames(video_path, threads=1))) for _ in range(args.repeat)), key=lambda r: r[0])
    runs = [timed(lambda: track.track_video(video_path, camera, markers, {"decode_threads": 1})) for _ in range(args.repeat)]
    wall, cpu_s, tracks = min(runs, key=lambda r: r[0])
    samples = sum(len(t["samples"]) for t in tracks.values())
    print(f"video: {video_path} ({info.width}x{info.height}, {info.codec}, {n} frames); one core (CPU {cpu}), OpenCV {cv2.__version__}")
    print(f"load average: {' '.join(f'{x:.1f}' for x in os.getloadavg())} (the wall figures share the core with it)")
    print(f"{'':28s} {'wall frames/s':>14s} {'CPU frames/s':>13s}")
    print(f"{'decode only':28s} {n / decode[0]:14.1f} {n / max(decode[1], 1e-9):13.1f}")
    print(f"{'track (decode+detect+pose)':28s} {n / wall:14.1f} {n / max(cpu_s, 1e-9):13.1f}")
    print(f"tracks: {len(tracks)}, samples: {samples}; best of {args.repeat} runs; target >= 30 frames/s")


if __name__ == "__main__":
    main()
