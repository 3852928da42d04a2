"""Writes the synthetic background photo of a bundled task: the workspace as the task camera sees it with
the movable objects, the robot and the furniture on the table removed (a wooden table top, the floor and
two painted walls, under one ceiling light, with sensor noise). There is no camera here to take the real
photo the paper composites its renders over, so this image stands in for it. Each pixel's ray from the
scene file's camera (its intrinsics and look_at) is intersected with the table top (the z = 0 plane over the
table entity's 1.2 m x 1.6 m top), the floor and the walls, so the table lines up with the physics-only
table entity. Stored as a JPEG (quality 90, 4:4:4: what a camera writes; the sensor noise makes a PNG
several times larger). Deterministic: a fixed seed and the pinned Pillow's encoder; the same scene file
gives the same bytes.

Usage: scripts/gen-background [TASK_DIR]   (default models/tasks/cup_in_drawer; writes TASK_DIR/background.jpg)
       scripts/gen-background --check [TASK_DIR]   exit 1 if the committed file differs
"""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SEED = 20260419
TABLE_HALF = (0.6, 0.8)  # the table asset's top: 1.2 m x 1.6 m, top face at z = 0
FLOOR_Z = -0.76
WALL_X, WALL_Y = 1.55, 1.35  # the back wall (x = const) and the side wall (y = const)
LIGHT = np.array([0.45, 0.1, 1.9])  # the ceiling light (m, world)


def jpeg_bytes(rgb: np.ndarray) -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(rgb).save(out, "JPEG", quality=90, subsampling=0)
    return out.getvalue()


def camera_rays(camera: dict):
    """The world origin and unit ray directions (H, W, 3) of the camera's pixel centres (Drake convention,
    the look_at of knowdemo::scene::look_at)."""
    k = camera["intrinsics"]
    w, h = int(k["width"]), int(k["height"])
    la = camera["look_at"]
    eye, target = np.array(la["eye"], float), np.array(la["target"], float)
    up = np.array(la.get("up", [0, 0, 1]), float)
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    d = ((u - k["cx"]) / k["fx"])[..., None] * x + ((v - k["cy"]) / k["fy"])[..., None] * y + z
    return eye, d / np.linalg.norm(d, axis=2, keepdims=True)


def smooth_noise(rng, shape, cells) -> np.ndarray:
    """Value noise in [0, 1]: a coarse random grid, bilinearly upsampled to ``shape``."""
    gh, gw = cells
    grid = rng.random((gh + 1, gw + 1))
    ys, xs = np.linspace(0, gh, shape[0]), np.linspace(0, gw, shape[1])
    y0, x0 = np.minimum(ys.astype(int), gh - 1), np.minimum(xs.astype(int), gw - 1)
    fy, fx = (ys - y0)[:, None], (xs - x0)[None, :]
    a, b = grid[y0][:, x0], grid[y0][:, x0 + 1]
    c, d = grid[y0 + 1][:, x0], grid[y0 + 1][:, x0 + 1]
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def texture(rng, table_xy, p, normal_kind):
    """Albedo (H, W, 3) in [0, 1] of each surface point ``p`` by its kind (0 table, 1 floor, 2 back wall,
    3 side wall)."""
    n = p.shape[:2]
    out = np.zeros(n + (3,))
    # wood: grain along the table's x, rings warped by low-frequency noise, darker streaks
    tx, ty = table_xy[..., 0], table_xy[..., 1]
    warp = 0.012 * np.sin(7.0 * tx + 2.0 * np.sin(3.0 * ty)) + 0.006 * np.sin(23.0 * tx + 5.0 * ty)
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (ty + warp) / 0.011)
    streak = smooth_noise(rng, n, (12, 16))
    wood = np.array([0.66, 0.5, 0.33])
    out_t = wood * (0.82 + 0.12 * grain[..., None] + 0.12 * streak[..., None])
    # floor: grey concrete with blotches; walls: off-white paint, a skirting board near the floor
    blotch = smooth_noise(rng, n, (24, 32))
    floor = np.array([0.42, 0.42, 0.44]) * (0.85 + 0.3 * blotch[..., None])
    paint = np.array([0.86, 0.84, 0.79]) * (0.96 + 0.06 * smooth_noise(rng, n, (6, 8))[..., None])
    skirting = (p[..., 2] < FLOOR_Z + 0.1)[..., None]
    wall = np.where(skirting, np.array([0.55, 0.53, 0.5]), paint)
    for kind, albedo in ((0, out_t), (1, floor), (2, wall), (3, wall)):
        out[normal_kind == kind] = albedo[normal_kind == kind]
    return out


def render(camera: dict, table_xyz) -> np.ndarray:
    rng = np.random.default_rng(SEED)
    eye, d = camera_rays(camera)
    h, w, _ = d.shape
    inf = np.full((h, w), np.inf)

    def plane(axis: int, value: float):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (value - eye[axis]) / d[..., axis]
        return np.where(t > 1e-6, t, np.inf)

    t_table = plane(2, 0.0)
    p = eye + t_table[..., None] * d
    local = p[..., :2] - np.asarray(table_xyz[:2])
    on_table = (np.abs(local[..., 0]) <= TABLE_HALF[0]) & (np.abs(local[..., 1]) <= TABLE_HALF[1])
    t_table = np.where(on_table, t_table, inf)
    ts = np.stack([t_table, plane(2, FLOOR_Z), plane(0, WALL_X), plane(1, WALL_Y)])
    kind = np.argmin(ts, axis=0)
    t = np.take_along_axis(ts, kind[None], 0)[0]
    p = eye + t[..., None] * d
    normals = np.array([[0, 0, 1], [0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)[kind]
    albedo = texture(rng, p[..., :2] - np.asarray(table_xyz[:2]), p, kind)
    # one ceiling light: Lambert with inverse-square falloff, plus ambient; the table's shadow on the floor
    to_light = LIGHT - p
    r2 = np.sum(to_light**2, axis=2)
    lambert = np.clip(np.sum(normals * to_light, axis=2) / np.sqrt(r2), 0.0, 1.0)
    s = (LIGHT[2] - 0.0) / np.maximum(LIGHT[2] - p[..., 2], 1e-6)
    shadow_xy = LIGHT[:2] + (p[..., :2] - LIGHT[:2]) * s[..., None] - np.asarray(table_xyz[:2])
    shadowed = (kind != 0) & (p[..., 2] < -1e-3) & (np.abs(shadow_xy[..., 0]) <= TABLE_HALF[0]) & (np.abs(shadow_xy[..., 1]) <= TABLE_HALF[1])
    light = 0.35 + 0.9 * lambert * (3.2 / (1.0 + r2)) * np.where(shadowed, 0.35, 1.0)
    rgb = albedo * light[..., None]
    # lens vignetting and a warm white balance, then sensor noise
    k = camera["intrinsics"]
    u, v = np.meshgrid(np.arange(w) + 0.5 - k["cx"], np.arange(h) + 0.5 - k["cy"])
    vignette = 1.0 - 0.25 * (u**2 + v**2) / (k["cx"] ** 2 + k["cy"] ** 2)
    rgb = rgb * vignette[..., None] * np.array([1.03, 1.0, 0.95])
    rgb = rgb * 255.0 + rng.normal(0.0, 1.6, rgb.shape)
    return np.clip(np.round(rgb), 0, 255).astype(np.uint8)


def main(argv: list[str]) -> int:
    check = "--check" in argv
    args = [a for a in argv if a != "--check"]
    task = Path(args[0]) if args else ROOT / "models/tasks/cup_in_drawer"
    scene = json.loads((task / "scene.json").read_text())
    (table,) = [e for e in scene["entities"] if e["id"] == "table"]
    rgb = render(scene["camera"], table["pose"]["xyz"])
    data = jpeg_bytes(rgb)
    out = task / "background.jpg"
    if check:
        same = out.is_file() and out.read_bytes() == data
        print(f"{out}: {'up to date' if same else 'differs from what scripts/gen-background writes'}")
        return 0 if same else 1
    out.write_bytes(data)
    print(f"wrote {out} ({rgb.shape[1]}x{rgb.shape[0]}, {len(data)} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
