"""Synthetic episodes for the dataset writer tests, shared by the main venv and the train venv tests.

Frames look like composited renders: a textured, photo-like background (smooth multi-scale noise, a
table-like lower half), a moving red cup (disc) and a grey arm (thick segment) with hard edges, and sensor
noise. Everything is a pure function of the seed, so a loader test can rebuild what the writer was given.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
FPS = 10
SIZE = 224
STATE_NAMES = [f"panda_joint{i}" for i in range(1, 8)] + ["gripper_width"]
ACTION_NAMES = [f"panda_joint{i}_target" for i in range(1, 8)] + ["gripper_command"]
TASKS = ["put the cup in the drawer", "close the drawer"]
SUBTASKS = ["reach", "grasp", "transport", "release"]
LENGTHS = (23, 31, 17)


def _smooth_noise(rng: np.random.Generator, size: int) -> np.ndarray:
    """Multi-scale value noise in [0, 1], [size, size]."""
    out = np.zeros((size, size))
    for cells, weight in ((4, 0.5), (8, 0.25), (16, 0.15), (32, 0.1)):
        grid = rng.random((cells + 1, cells + 1))
        coords = np.linspace(0, cells, size, endpoint=False)
        i = coords.astype(int)
        f = coords - i
        f = f * f * (3 - 2 * f)
        top = grid[i][:, i] * (1 - f)[None, :] + grid[i][:, i + 1] * f[None, :]
        bottom = grid[i + 1][:, i] * (1 - f)[None, :] + grid[i + 1][:, i + 1] * f[None, :]
        out += weight * (top * (1 - f)[:, None] + bottom * f[:, None])
    return out


def background(seed: int) -> np.ndarray:
    """A photo-like workspace background, float [size, size, 3] in 0..255."""
    rng = np.random.default_rng(seed)
    wall = _smooth_noise(rng, SIZE)
    wood = _smooth_noise(rng, SIZE)
    yy = np.arange(SIZE)[:, None].repeat(SIZE, axis=1)
    img = np.empty((SIZE, SIZE, 3))
    img[..., 0] = 150 + 60 * wall
    img[..., 1] = 160 + 50 * wall
    img[..., 2] = 175 + 50 * wall
    table = yy > SIZE * 0.55
    grain = 0.5 + 0.5 * np.sin(np.arange(SIZE)[None, :] / 3.0 + 8 * wood)
    for c, (base, amp) in enumerate(((110, 50), (80, 35), (55, 25))):
        img[..., c] = np.where(table, base + amp * (0.6 * wood + 0.4 * grain), img[..., c])
    return img


def frames(seed: int, length: int) -> np.ndarray:
    """uint8 frames [length, size, size, 3] of one episode."""
    rng = np.random.default_rng(seed + 1000)
    bg = background(seed)
    yy, xx = np.mgrid[0:SIZE, 0:SIZE].astype(np.float64)
    out = np.empty((length, SIZE, SIZE, 3), dtype=np.uint8)
    for t in range(length):
        img = bg.copy()
        cx, cy = 60 + 3.0 * t, 150 - 20 * np.sin(t / 6)
        img[(xx - cx) ** 2 + (yy - cy) ** 2 < 14**2] = (200, 30, 35)
        # The arm: a thick segment from the top-left corner to near the cup.
        ax, ay = cx - 10, cy - 25
        d = np.abs((ay - 0) * xx - (ax - 0) * yy) / np.hypot(ax, ay)
        along = (xx * ax + yy * ay) / (ax * ax + ay * ay)
        arm = (d < 9) & (along > 0) & (along < 1)
        img[arm] = 0.5 * img[arm] + 0.5 * np.array([120.0, 122.0, 128.0]) + 40
        img += rng.normal(0, 1.5, img.shape)
        out[t] = np.clip(np.round(img), 0, 255).astype(np.uint8)
    return out


def lerobot_dataset(cameras=("front",)) -> dict:
    return {
        "fps": FPS,
        "robot_type": "panda",
        "state_names": STATE_NAMES,
        "action_names": ACTION_NAMES,
        "cameras": list(cameras),
        "labels": ["subtask_index", "mode_index", "verified"],
        "subtasks": SUBTASKS,
    }


def lerobot_episode(e: int, length: int, cameras=("front",)) -> dict:
    """Episode ``e``: smooth joint trajectories, next-state actions, labels, one frame stream per camera."""
    t = np.arange(length)[:, None] / FPS
    joints = 0.3 * np.sin(0.7 * t + np.arange(7)[None, :] + e) + np.linspace(-1, 1, 7)[None, :]
    gripper = 0.04 * (t[:, 0] < length / (2 * FPS))
    state = np.concatenate([joints, gripper[:, None]], axis=1).astype(np.float32)
    action = np.concatenate([state[1:], state[-1:]], axis=0)
    episode = {
        "task": TASKS[e % 2],
        "observation.state": state,
        "action": action,
        "subtask_index": (np.arange(length) * len(SUBTASKS) // length).astype(np.int64),
        "mode_index": np.full(length, e % 3, dtype=np.int64),
        "verified": np.full(length, e != 1),
    }
    for k, camera in enumerate(cameras):
        episode[f"observation.images.{camera}"] = frames(100 * e + k, length)
    return episode


def lerobot_episodes(lengths=LENGTHS, cameras=("front",)) -> list[dict]:
    return [lerobot_episode(e, n, cameras) for e, n in enumerate(lengths)]


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """Peak signal-to-noise ratio of two uint8-range images, in dB."""
    mse = np.mean((np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)) ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


def writer_python() -> str:
    """The main venv's interpreter, which has the writers' dependencies (av, pyarrow, h5py)."""
    return os.environ.get("KNOWDEMO_PYTHON", str(ROOT / ".venv" / "bin" / "python"))


# The loader tests' cameras and action chunk length (frames).
LOADER_CAMERAS = ("front", "wrist")
ACTION_CHUNK = 6


def action_chunk() -> dict:
    """``delta_timestamps`` asking LeRobotDataset for ACTION_CHUNK actions from each frame on."""
    return {"action": [k / FPS for k in range(ACTION_CHUNK)]}


def exported(tmp: Path, episodes: list[dict], version: str) -> Path:
    """The LeRobot ``version`` export of ``episodes`` (LOADER_CAMERAS) by the main venv's CLI, in tmp/ds."""
    tmp.mkdir(parents=True, exist_ok=True)
    run = export_with_cli(tmp, "lerobot", lerobot_dataset(LOADER_CAMERAS), episodes, tmp / "ds", "--format", version)
    assert run.returncode == 0, run.stderr
    return tmp / "ds"


def recorder_case(tmp: Path, episodes: list[dict], version: str) -> tuple[Path, dict, list[dict]]:
    """For comparing with lerobot's own recorder: our export of two 12-frame episodes, the features to
    create lerobot's dataset with (from our info.json), and those episodes."""
    short = [{k: (v if k == "task" else v[:12]) for k, v in e.items()} for e in episodes[:2]]
    ours = exported(tmp, short, version)
    info = json.loads((ours / "meta/info.json").read_text())
    defaults = ("timestamp", "frame_index", "episode_index", "index", "task_index")
    features = {k: {key: (tuple(v) if key == "shape" else v) for key, v in ft.items() if key != "info"}
                for k, ft in info["features"].items() if k not in defaults}
    return ours, features, short


def recorder_frames(episode: dict):
    """An episode's frames as lerobot's ``add_frame`` takes them (scalars as [1] arrays), without the task."""
    length = episode["observation.state"].shape[0]
    for t in range(length):
        yield {k: (np.array([v[t]]) if v.ndim == 1 else v[t]) for k, v in episode.items() if k != "task"}


def write_input_pair(json_path: Path, npz_path: Path, dataset: dict, episodes: list[dict]) -> None:
    """The documented JSON + npz input of flat (LeRobot) episodes, written as the Rust side writes it."""
    arrays, entries = {}, []
    for i, episode in enumerate(episodes):
        key = f"ep{i}"
        entries.append({"key": key, "task": episode["task"]})
        arrays.update({f"{key}/{name}": value for name, value in episode.items() if name != "task"})
    np.savez(npz_path, **arrays)
    json_path.write_text(json.dumps({"dataset": dataset, "episodes": entries}))


def export_with_cli(tmp: Path, target: str, dataset: dict, episodes: list[dict], out: Path, *extra: str):
    """Runs ``python -m knowdemo_bridge.export`` in the main venv on a JSON + npz pair of the episodes."""
    json_path, npz_path = tmp / "input.json", tmp / "input.npz"
    write_input_pair(json_path, npz_path, dataset, episodes)
    cmd = [writer_python(), "-m", "knowdemo_bridge.export", target, "--input", str(json_path),
           "--arrays", str(npz_path), "--out", str(out), *extra]
    env = dict(os.environ, PYTHONPATH=str(ROOT / "python_bridge"))
    return subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)


def check_meta(ds, lengths: list[int], images: dict[str, tuple]) -> None:
    """A loaded dataset's frames and episodes (``lengths``), fps, robot type, state and action shapes, state
    names, and the shape of each image feature in ``images``."""
    assert len(ds) == sum(lengths)
    assert ds.num_episodes == len(lengths)
    assert ds.fps == FPS
    assert ds.meta.robot_type == "panda"
    assert ds.meta.shapes["observation.state"] == (8,)
    assert ds.meta.shapes["action"] == (8,)
    assert ds.meta.names["observation.state"] == STATE_NAMES
    for key, shape in images.items():
        assert ds.meta.shapes[key] == shape, key


def loaded_frames(ds, episodes: list[dict], lengths: list[int]):
    """Yields ``(episode index, frame index, episode, item)`` for every frame of ``ds`` in order, asserting
    that the item's episode, frame and global indices are those."""
    index = 0
    for e, episode in enumerate(episodes):
        for t in range(lengths[e]):
            item = ds[index]
            assert item["episode_index"].item() == e and item["frame_index"].item() == t
            assert item["index"].item() == index
            yield e, t, episode, item
            index += 1


def check_loaded(ds, episodes: list[dict], chunk: int, cameras=("front",), subtasks: bool = False) -> None:
    """Asserts that a real ``LeRobotDataset`` ``ds`` gives back ``episodes`` frame by frame.

    Every frame: state equal to the input (1e-6), labels equal, the task string, an action chunk of
    ``chunk`` frames (``delta_timestamps``) equal to the input with the tail past the episode's end padded,
    and every camera's decoded image within PSNR >= 35 dB of the input frame.
    """
    lengths = [e["observation.state"].shape[0] for e in episodes]
    check_meta(ds, lengths, {f"observation.images.{camera}": (SIZE, SIZE, 3) for camera in cameras})
    assert ds.meta.names["action"] == ACTION_NAMES
    worst = float("inf")
    for e, t, episode, item in loaded_frames(ds, episodes, lengths):
        assert abs(item["timestamp"].item() - t / FPS) < 1e-6
        assert item["task"] == episode["task"]
        np.testing.assert_allclose(item["observation.state"].numpy(), episode["observation.state"][t], atol=1e-6)
        steps = np.minimum(np.arange(t, t + chunk), lengths[e] - 1)
        assert tuple(item["action"].shape) == (chunk, 8)
        np.testing.assert_allclose(item["action"].numpy(), episode["action"][steps], atol=1e-6)
        assert item["action_is_pad"].tolist() == [t + k >= lengths[e] for k in range(chunk)]
        for label in ("subtask_index", "mode_index", "verified"):
            assert item[label].item() == episode[label][t]
        if subtasks:
            assert item["subtask"] == SUBTASKS[episode["subtask_index"][t]]
        for camera in cameras:
            key = f"observation.images.{camera}"
            image = item[key]
            assert tuple(image.shape) == (3, SIZE, SIZE)
            decoded = np.round(image.numpy().transpose(1, 2, 0) * 255)
            worst = min(worst, psnr(decoded, episode[key][t]))
    assert worst >= 35, f"worst decoded frame PSNR {worst:.1f} dB"


def knowdemo_binary() -> Path:
    """The release binary ``cargo test --release`` / ``scripts/setup`` built."""
    return Path(os.environ.get("KNOWDEMO_BIN", str(ROOT / "target" / "release" / "knowdemo")))


def generated_dataset(tmp: Path) -> Path:
    """A dataset generated by the real stack with both cameras' images: ``$KNOWDEMO_GENERATED_DATASET`` when
    set (scripts/test generates one for both loader runs), else ``generate --budget 2 --seed 3 --cameras
    front,wrist`` into tmp."""
    given = os.environ.get("KNOWDEMO_GENERATED_DATASET")
    if given:
        return Path(given)
    out = tmp / "generated"
    cmd = [str(knowdemo_binary()), "generate", str(ROOT / "models/tasks/cup_in_drawer"), "--budget", "2",
           "--seed", "3", "--cameras", "front,wrist", "--out", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr
    return out


def cli_export(tmp: Path, version: str) -> tuple[Path, list[dict]]:
    """``knowdemo export lerobot --format version`` of a generated dataset, and the MCAP's per-frame arrays
    (``mcap_episode``, read in the main venv) per episode: task, state [T, 8], images [T, H, W, 3] and, when
    recorded, wrist_images [T, H, W, 3]."""
    dataset = generated_dataset(tmp)
    out = tmp / "lerobot"
    run = subprocess.run([str(knowdemo_binary()), "export", "lerobot", str(dataset), "--out", str(out),
                          "--format", version], capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr
    npz = tmp / "reference.npz"
    reader = Path(__file__).with_name("mcap_episode.py")
    run = subprocess.run([writer_python(), str(reader), str(dataset), str(npz)], capture_output=True, text=True,
                         check=False)
    assert run.returncode == 0, run.stderr
    with np.load(npz) as arrays:
        count = len({name.split("/")[0] for name in arrays.files})
        episodes = [{key: arrays[f"e{i}/{key}"] for key in ("task", "state", "images", "wrist_images")
                     if f"e{i}/{key}" in arrays.files} for i in range(count)]
    for episode in episodes:
        episode["task"] = str(episode["task"])
    return out, episodes


def check_cli_export(ds, episodes: list[dict], chunk: int) -> None:
    """Asserts that a real ``LeRobotDataset`` ``ds`` of ``knowdemo export lerobot`` (joint-position actions)
    gives back the MCAP's episodes: frames and episodes, fps, shapes and names, the task string, joint
    positions and gripper width (1e-6), an action chunk of ``chunk`` frames (``delta_timestamps``) equal to
    the next frames' joint positions with a 0/1 gripper command, and every camera's decoded images (the
    fixed camera's ``observation.images.front``, the wrist camera's ``observation.images.wrist``) within
    PSNR >= 35 dB of the MCAP's."""
    lengths = [e["state"].shape[0] for e in episodes]
    height, width = episodes[0]["images"].shape[1:3]
    assert all("wrist_images" in e for e in episodes), "the dataset lacks wrist images (generate --cameras front,wrist)"
    assert all(e["wrist_images"].shape == e["images"].shape for e in episodes)
    # the two cameras see different views
    assert not np.array_equal(episodes[0]["wrist_images"][0], episodes[0]["images"][0])
    cameras = {"observation.images.front": "images", "observation.images.wrist": "wrist_images"}
    check_meta(ds, lengths, {key: (height, width, 3) for key in cameras})
    worst = float("inf")
    for e, t, episode, item in loaded_frames(ds, episodes, lengths):
        assert item["task"] == episode["task"]
        np.testing.assert_allclose(item["observation.state"].numpy(), episode["state"][t], atol=1e-6)
        steps = np.minimum(np.arange(t, t + chunk) + 1, lengths[e] - 1)
        action = item["action"].numpy()
        assert action.shape == (chunk, 8)
        np.testing.assert_allclose(action[:, :7], episode["state"][steps, :7], atol=1e-6)
        assert set(np.unique(action[:, 7])) <= {0.0, 1.0}
        assert item["action_is_pad"].tolist() == [t + k >= lengths[e] for k in range(chunk)]
        assert item["verified"].item()
        for key, images in cameras.items():
            image = item[key]
            assert tuple(image.shape) == (3, height, width)
            decoded = np.round(image.numpy().transpose(1, 2, 0) * 255)
            worst = min(worst, psnr(decoded, episode[images][t]))
    assert worst >= 35, f"worst decoded frame PSNR {worst:.1f} dB"
