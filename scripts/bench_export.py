"""Export benchmark: seconds to write N episodes of 224x224 RGB at 10 Hz, and bytes per frame, per format.

Prints wall seconds and the process's CPU seconds (all threads): on a busy machine the wall time says
little, while CPU seconds bound the wall time on an idle one from above (no parallelism at all) and, over
the 2 cores, from below.

Frames look like the loader tests' (a photo-like background, a moving cup and arm, sensor noise): a pool of
distinct episodes is made first and cycled, so only the writers are timed. Run by scripts/bench-export.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python_bridge"))
sys.path.insert(0, str(ROOT / "python_bridge" / "tests"))

import export_fixtures as fx  # noqa: E402
from knowdemo_bridge.export import LEROBOT_DEFAULT, RobomimicWriter, lerobot_writer  # noqa: E402

POOL = 8


def episode_frames(seed: int, length: int) -> np.ndarray:
    """Frames like ``export_fixtures.frames``, drawn with slicing (fast enough for thousands)."""
    rng = np.random.default_rng(seed)
    bg = fx.background(seed)
    noise = rng.normal(0, 1.5, (4, fx.SIZE, fx.SIZE, 3))
    yy, xx = np.mgrid[-14:15, -14:15]
    disc = xx**2 + yy**2 < 14**2
    out = np.empty((length, fx.SIZE, fx.SIZE, 3), dtype=np.uint8)
    for t in range(length):
        img = bg + noise[t % 4]
        cx, cy = int(30 + (150 * t) // length), int(150 - 20 * np.sin(t / 6))
        img[cy - 14:cy + 15, cx - 14:cx + 15][disc] = (200, 30, 35)
        arm_x = slice(max(0, cx - 40), cx - 5)
        img[max(0, cy - 60):cy - 20, arm_x] = 0.5 * img[max(0, cy - 60):cy - 20, arm_x] + 100
        out[t] = np.clip(img, 0, 255).astype(np.uint8)
    return out


def lerobot_pool(length: int) -> list[dict]:
    pool = []
    for e in range(POOL):
        episode = fx.lerobot_episode(e, length, cameras=())
        episode["observation.images.front"] = episode_frames(e, length)
        pool.append(episode)
    return pool


def robomimic_episode(lerobot: dict) -> dict:
    length = lerobot["action"].shape[0]
    return {
        "obs": {"robot0_joint_pos": lerobot["observation.state"][:, :7],
                "robot0_gripper_qpos": lerobot["observation.state"][:, 7:],
                "agentview_image": lerobot["observation.images.front"]},
        "actions": lerobot["action"],
        "states": lerobot["observation.state"],
        "rewards": np.zeros(length),
        "dones": np.zeros(length, dtype=np.int64),
    }


def size_bytes(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def run(name: str, make_writer, episodes, count: int, frames: int, out: Path) -> None:
    start, cpu = time.perf_counter(), time.process_time()
    writer = make_writer(out)
    for i in range(count):
        writer.add_episode(episodes[i % len(episodes)])
    writer.finish()
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    total = size_bytes(out)
    print(f"{name:12s} {seconds:6.1f} s ({cpu:6.1f} s CPU, all threads)  {frames / seconds:5.0f} frames/s  "
          f"{total / frames:6.0f} bytes/frame  ({total / 1e6:.0f} MB)", flush=True)


def video_quality(pool: list[dict], dataset: dict, tmp: Path) -> None:
    """PSNR of one episode's frames decoded from the default encoding, from LeRobot's, and through 4:2:0."""
    import av

    frames = pool[0]["observation.images.front"]
    for name, settings in (("default", None), ("LeRobot's (AV1 4:2:0 crf 30)", LEROBOT_DEFAULT)):
        spec = dict(dataset, video=dataclasses.asdict(settings)) if settings else dataset
        writer = lerobot_writer(tmp / f"quality-{len(name)}", spec, "v3.0")
        writer.add_episode(pool[0])
        root = writer.finish()
        with av.open(str(root / "videos/observation.images.front/chunk-000/file-000.mp4")) as container:
            decoded = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
        coded = [fx.psnr(a, b) for a, b in zip(frames, decoded, strict=True)]
        print(f"video PSNR, {name} settings: min {min(coded):.1f} dB, mean {np.mean(coded):.1f} dB")
    halved = [fx.psnr(f, av.VideoFrame.from_ndarray(f, format="rgb24").reformat(format="yuv420p")
                      .reformat(format="rgb24").to_ndarray()) for f in frames]
    print(f"video PSNR, 4:2:0 round trip alone (no coding): min {min(halved):.1f} dB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--length", type=int, default=150, help="frames per episode")
    parser.add_argument("--formats", default="v3.0,v2.1,robomimic")
    args = parser.parse_args()
    pool = lerobot_pool(args.length)
    frames = args.episodes * args.length
    dataset = fx.lerobot_dataset()
    raw = fx.SIZE * fx.SIZE * 3
    print(f"{args.episodes} episodes x {args.length} frames of {fx.SIZE}x{fx.SIZE} RGB at {fx.FPS} Hz "
          f"({frames} frames, raw {raw} bytes/frame), {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="bench-export-") as tmp:
        video_quality(pool, dataset, Path(tmp))
        for name in args.formats.split(","):
            if name == "robomimic":
                demos = [robomimic_episode(e) for e in pool]
                env = {"env_args": {"env_name": "bench", "type": 4, "env_kwargs": {}}}
                run(name, lambda o: RobomimicWriter(o, env), demos, args.episodes, frames, Path(tmp) / "demo.hdf5")
            else:
                run(f"lerobot {name}", lambda o, v=name: lerobot_writer(o, dataset, v), pool, args.episodes,
                    frames, Path(tmp) / name)

if __name__ == "__main__":
    main()
