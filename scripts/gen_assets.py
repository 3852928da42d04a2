"""Writes knowdemo's bundled digital-twin assets: URDF files with OBJ meshes and a parts sidecar per asset.

Every asset lives in ``models/assets/<name>/``: ``<name>.urdf`` (links, joints with limits, inertias,
collision geometry as boxes or convex OBJ pieces with Drake friction, visual OBJ meshes with URDF colours),
``<name>.parts.json`` (the semantic parts: contact patches, containment volumes, support regions, handle
axes; format in docs/assets.md) and ``meshes/*.obj``.

Conventions: SI units, radians. An asset's frame has z up and its origin at the bottom centre of its
footprint (the table's at the centre of its top surface); an articulated asset's front faces +x. Drake
treats a mesh collision shape as its convex hull, so concave shapes (the cup, the banana, the plate's lip)
are decomposed into convex pieces: the cup's cavity stays open.

Deterministic: meshes are written with fixed precision and no timestamps, so the same script writes the
same bytes. ``--check`` compares instead of writing.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "models" / "assets"

FRICTION_OBJECT = (0.7, 0.6)  # (static, dynamic)
FRICTION_FURNITURE = (0.6, 0.5)
HYDRO_MODULUS_PA = 1e7  # hydroelastic modulus of the free objects (stiff rubber)


# ---------------------------------------------------------------------------------------------------------
# meshes


def box_mesh(lo, hi) -> trimesh.Trimesh:
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi - lo)
    m.apply_translation((lo + hi) / 2)
    return m


def hull(points) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, float))


def circle(r, n, phase=0.0, z=0.0):
    a = phase + 2 * math.pi * np.arange(n) / n
    return np.stack([r * np.cos(a), r * np.sin(a), np.full(n, z)], axis=1)


def cylinder(r, z0, z1, n=32) -> trimesh.Trimesh:
    return hull(np.vstack([circle(r, n, z=z0), circle(r, n, z=z1)]))


def ring_segments(r_in, r_out, z0, z1, n):
    """n convex pieces of a thick-walled ring (each the hull of an annular sector; its inner face is a
    chord, at most r_in * (1 - cos(pi / n)) inside the inner circle)."""
    pieces = []
    for k in range(n):
        a0 = 2 * math.pi * k / n
        a1 = 2 * math.pi * (k + 1) / n
        am = (a0 + a1) / 2
        pts = []
        for z in (z0, z1):
            for a in (a0, a1):
                pts.append((r_in * math.cos(a), r_in * math.sin(a), z))
            for a in (a0, am, a1):
                pts.append((r_out * math.cos(a), r_out * math.sin(a), z))
        pieces.append(hull(pts))
    return pieces


def revolve(profile, n=48) -> trimesh.Trimesh:
    """A closed surface of revolution about z from a (r, z) profile that starts and ends on the axis."""
    verts = []
    rings = []
    for r, z in profile:
        if r == 0.0:
            rings.append([len(verts)])
            verts.append((0.0, 0.0, z))
        else:
            idx = list(range(len(verts), len(verts) + n))
            rings.append(idx)
            verts.extend(map(tuple, circle(r, n, z=z)))
    faces = []
    for a, b in zip(rings[:-1], rings[1:]):
        for k in range(n):
            k1 = (k + 1) % n
            if len(a) == 1:
                faces.append((a[0], b[k1], b[k]))
            elif len(b) == 1:
                faces.append((a[k], a[k1], b[0]))
            else:
                faces.append((a[k], a[k1], b[k1]))
                faces.append((a[k], b[k1], b[k]))
    m = trimesh.Trimesh(np.array(verts), np.array(faces), process=True)
    trimesh.repair.fix_normals(m)
    return m


def banana_rings(n_rings=25, n_sides=12):
    """Ring centres and radii of the banana: an arc in the xy plane, tapered, every ring's bottom at z=0."""
    arc_r = 0.12
    half_angle = 0.72  # total arc length ~ 0.17 m
    rings = []
    for i in range(n_rings):
        s = i / (n_rings - 1)
        a = -half_angle + 2 * half_angle * s
        radius = 0.008 + 0.011 * math.sin(math.pi * s) ** 0.6
        cx = arc_r * math.cos(a) - arc_r * math.cos(half_angle) * 0.0 - arc_r
        cy = arc_r * math.sin(a)
        # the polygon has a flat bottom edge: vertices at pi/n + k*2pi/n
        cz = radius * math.cos(math.pi / n_sides)
        tangent = np.array([-math.sin(a), math.cos(a), 0.0])
        normal = np.array([math.cos(a), math.sin(a), 0.0])
        pts = []
        for k in range(n_sides):
            t = math.pi / n_sides + 2 * math.pi * k / n_sides - math.pi / 2
            p = np.array([cx, cy, cz]) + radius * (math.cos(t) * normal + math.sin(t) * np.array([0, 0, 1.0]))
            pts.append(p)
        rings.append((np.array(pts), tangent))
    # shift so that the bounding box is centred on the origin in x and y
    allp = np.vstack([r for r, _ in rings])
    centre = (allp.min(axis=0) + allp.max(axis=0)) / 2
    centre[2] = 0.0
    return [(r - centre, t) for r, t in rings]


def banana_visual() -> trimesh.Trimesh:
    rings = banana_rings()
    n = len(rings[0][0])
    verts = [p for r, _ in rings for p in r]
    caps = [r.mean(axis=0) for r, _ in (rings[0], rings[-1])]
    verts += caps
    faces = []
    for i in range(len(rings) - 1):
        for k in range(n):
            a, b = i * n + k, i * n + (k + 1) % n
            c, d = a + n, b + n
            faces += [(a, b, d), (a, d, c)]
    c0, c1 = len(verts) - 2, len(verts) - 1
    last = (len(rings) - 1) * n
    for k in range(n):
        faces.append((c0, (k + 1) % n, k))
        faces.append((c1, last + k, last + (k + 1) % n))
    m = trimesh.Trimesh(np.array(verts), np.array(faces), process=True)
    trimesh.repair.fix_normals(m)
    return m


def banana_collision(pieces=6):
    rings = banana_rings()
    step = (len(rings) - 1) / pieces
    out = []
    for p in range(pieces):
        i0, i1 = round(p * step), round((p + 1) * step)
        out.append(hull(np.vstack([rings[i][0] for i in range(i0, i1 + 1)])))
    return out


def orange_mesh(subdivisions) -> trimesh.Trimesh:
    r = 0.037
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=r)
    v = m.vertices.copy()
    flat = -0.034  # a small flat base (oranges sit on one)
    v[:, 2] = np.maximum(v[:, 2], flat)
    v[:, 2] -= flat
    return trimesh.Trimesh(v, m.faces, process=True)


# ---------------------------------------------------------------------------------------------------------
# URDF writing


def fmt(x) -> str:
    s = f"{float(x):.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def vec(v) -> str:
    return " ".join(fmt(x) for x in v)


def write_obj(path: Path, mesh: trimesh.Trimesh, files: dict, normals: str | None = None) -> None:
    """Writes an OBJ; ``normals`` = "face" (flat shading), "vertex" (smooth) or None (collision meshes).
    Drake's renderer needs normals in visual meshes."""
    lines = [f"# knowdemo asset mesh ({len(mesh.vertices)} vertices, {len(mesh.faces)} triangles)"]
    lines += [f"v {fmt(a)} {fmt(b)} {fmt(c)}" for a, b, c in mesh.vertices]
    if normals == "face":
        lines += [f"vn {fmt(a)} {fmt(b)} {fmt(c)}" for a, b, c in mesh.face_normals]
        lines += [f"f {a + 1}//{k + 1} {b + 1}//{k + 1} {c + 1}//{k + 1}" for k, (a, b, c) in enumerate(mesh.faces)]
    elif normals == "vertex":
        lines += [f"vn {fmt(a)} {fmt(b)} {fmt(c)}" for a, b, c in mesh.vertex_normals]
        lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in mesh.faces]
    else:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    files[path] = "\n".join(lines) + "\n"


class Link:
    def __init__(self, name: str, mass: float, friction=FRICTION_OBJECT, hydro="compliant"):
        self.name = name
        # Drake hydroelastic contact: objects compliant, furniture rigid (flat faces on flat faces then
        # press over an area instead of at one point, so resting objects do not rock).
        self.hydro = hydro
        self.mass = mass
        self.friction = friction
        self.collisions = []  # (name, kind, data, mesh)
        self.visuals = {}  # rgba -> [meshes]
        self.smooth = False  # vertex normals in the visual meshes (curved objects)

    def box(self, name, lo, hi, rgba, visual=True):
        m = box_mesh(lo, hi)
        self.collisions.append((name, "box", (lo, hi), m))
        if visual:
            self.visuals.setdefault(rgba, []).append(m)

    def convex(self, name, mesh, rgba=None):
        self.collisions.append((name, "mesh", None, mesh))
        if rgba is not None:
            self.visuals.setdefault(rgba, []).append(mesh)

    def visual(self, mesh, rgba):
        self.visuals.setdefault(rgba, []).append(mesh)

    def inertial(self):
        total = 0.0
        pieces = []
        for _, _, _, m in self.collisions:
            vol = abs(m.volume)
            pieces.append((vol, m))
            total += vol
        density = self.mass / total
        com = sum(vol * m.center_mass for vol, m in pieces) / total
        inertia = np.zeros((3, 3))
        for vol, m in pieces:
            mi = vol * density
            m2 = m.copy()
            m2.density = density
            d = m.center_mass - com
            inertia += m2.moment_inertia + mi * (d @ d * np.eye(3) - np.outer(d, d))
        return com, inertia

    def urdf(self, asset: str, files: dict, mesh_dir: Path) -> str:
        out = [f'  <link name="{self.name}">']
        com, inertia = self.inertial()
        out.append("    <inertial>")
        out.append(f'      <origin xyz="{vec(com)}" rpy="0 0 0"/>')
        out.append(f'      <mass value="{fmt(self.mass)}"/>')
        i = inertia
        out.append(
            f'      <inertia ixx="{i[0, 0]:.6e}" ixy="{i[0, 1]:.6e}" ixz="{i[0, 2]:.6e}" '
            f'iyy="{i[1, 1]:.6e}" iyz="{i[1, 2]:.6e}" izz="{i[2, 2]:.6e}"/>'
        )
        out.append("    </inertial>")
        for k, (rgba, meshes) in enumerate(self.visuals.items()):
            fname = f"{self.name}_visual_{k}.obj"
            write_obj(mesh_dir / fname, trimesh.util.concatenate(meshes), files, "vertex" if self.smooth else "face")
            out.append(f'    <visual name="{self.name}_visual_{k}">')
            out.append(f'      <geometry><mesh filename="meshes/{fname}"/></geometry>')
            out.append(f'      <material name="{asset}_{self.name}_{k}"><color rgba="{vec(rgba)}"/></material>')
            out.append("    </visual>")
        mu_s, mu_d = self.friction
        for name, kind, data, mesh in self.collisions:
            out.append(f'    <collision name="{name}">')
            if kind == "box":
                lo, hi = (np.asarray(x, float) for x in data)
                out.append(f'      <origin xyz="{vec((lo + hi) / 2)}" rpy="0 0 0"/>')
                out.append(f'      <geometry><box size="{vec(hi - lo)}"/></geometry>')
            else:
                fname = f"{name}.obj"
                write_obj(mesh_dir / fname, mesh, files)
                out.append(f'      <geometry><mesh filename="meshes/{fname}"/></geometry>')
            out.append("      <drake:proximity_properties>")
            out.append(f'        <drake:mu_static value="{fmt(mu_s)}"/>')
            out.append(f'        <drake:mu_dynamic value="{fmt(mu_d)}"/>')
            if self.hydro == "compliant":
                out.append("        <drake:compliant_hydroelastic/>")
                out.append(f'        <drake:hydroelastic_modulus value="{HYDRO_MODULUS_PA:.0e}"/>')
            else:
                out.append("        <drake:rigid_hydroelastic/>")
            out.append("      </drake:proximity_properties>")
            out.append("    </collision>")
        out.append("  </link>")
        return "\n".join(out)


def joint_xml(name, kind, parent, child, xyz, axis, lower, upper, effort, velocity, damping, friction):
    return "\n".join(
        [
            f'  <joint name="{name}" type="{kind}">',
            f'    <origin xyz="{vec(xyz)}" rpy="0 0 0"/>',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <axis xyz="{vec(axis)}"/>',
            f'    <limit lower="{fmt(lower)}" upper="{fmt(upper)}" effort="{fmt(effort)}" velocity="{fmt(velocity)}"/>',
            f'    <dynamics damping="{fmt(damping)}" friction="{fmt(friction)}"/>',
            "  </joint>",
        ]
    )


def write_asset(name, links, joints, parts, files, description):
    d = OUT / name
    body = [
        '<?xml version="1.0"?>',
        f"<!-- knowdemo asset {name}: generated by scripts/gen-assets; do not edit by hand. -->",
        f'<robot name="{name}" xmlns:drake="http://drake.mit.edu">',
    ]
    for link in links:
        body.append(link.urdf(name, files, d / "meshes"))
    body += joints
    body.append("</robot>")
    files[d / f"{name}.urdf"] = "\n".join(body) + "\n"
    sidecar = {
        "format": "knowdemo.parts/1",
        "type": name if name not in ("box", "can", "bottle") else name,
        "description": description,
        "urdf": f"{name}.urdf",
        "parts": parts,
    }
    files[d / f"{name}.parts.json"] = json.dumps(sidecar, indent=2) + "\n"


def frame(xyz=(0, 0, 0), rpy=(0, 0, 0)):
    return {"xyz": [round(float(x), 6) for x in xyz], "rpy": [round(float(x), 6) for x in rpy]}


def region(kind, shape, xyz=(0, 0, 0), rpy=(0, 0, 0), **extra):
    r = {"kind": kind, "frame": frame(xyz, rpy), "shape": shape}
    r.update(extra)
    return r


# ---------------------------------------------------------------------------------------------------------
# the assets

WOOD = (0.72, 0.6, 0.45, 1.0)
LEG = (0.35, 0.3, 0.25, 1.0)
CAB = (0.86, 0.86, 0.82, 1.0)
DRAWER = (0.5, 0.66, 0.82, 1.0)
METAL = (0.25, 0.25, 0.27, 1.0)
SILVER = (0.75, 0.75, 0.78, 1.0)
MW = (0.3, 0.3, 0.33, 1.0)
GLASS = (0.12, 0.12, 0.15, 1.0)
HALF_PI = math.pi / 2


def table(files):
    top = Link("table", 20.0, FRICTION_FURNITURE, "rigid")
    top.box("table_top", (-0.6, -0.8, -0.04), (0.6, 0.8, 0.0), WOOD)
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * 0.55, sy * 0.75
            top.visual(box_mesh((x - 0.025, y - 0.025, -0.75), (x + 0.025, y + 0.025, -0.04)), LEG)
    parts = {
        "top": {
            "link": "table",
            "region": region("support_region", {"rectangle": {"size": [1.16, 1.56]}}),
        }
    }
    write_asset("table", [top], [], parts, files, "A 1.2 m x 1.6 m table; its top surface is z = 0.")


def drawer_cabinet(files):
    body = Link("body", 8.0, FRICTION_FURNITURE, "rigid")
    body.box("body_lower", (-0.15, -0.18, 0.0), (0.15, 0.18, 0.155), CAB)
    body.box("body_side_left", (-0.15, 0.16, 0.155), (0.15, 0.18, 0.285), CAB)
    body.box("body_side_right", (-0.15, -0.18, 0.155), (0.15, -0.16, 0.285), CAB)
    body.box("body_back", (-0.15, -0.16, 0.155), (-0.135, 0.16, 0.285), CAB)
    body.box("body_top", (-0.15, -0.18, 0.285), (0.15, 0.18, 0.30), CAB)
    drawer = Link("drawer", 1.0, FRICTION_FURNITURE, "rigid")
    drawer.box("drawer_front", (0.132, -0.158, 0.157), (0.150, 0.158, 0.283), DRAWER)
    drawer.box("drawer_bottom", (-0.13, -0.155, 0.157), (0.132, 0.155, 0.167), DRAWER)
    drawer.box("drawer_side_left", (-0.13, 0.145, 0.167), (0.132, 0.155, 0.27), DRAWER)
    drawer.box("drawer_side_right", (-0.13, -0.155, 0.167), (0.132, -0.145, 0.27), DRAWER)
    drawer.box("drawer_back", (-0.13, -0.145, 0.167), (-0.12, 0.145, 0.27), DRAWER)
    drawer.box("handle_post_left", (0.150, 0.045, 0.216), (0.175, 0.055, 0.224), METAL)
    drawer.box("handle_post_right", (0.150, -0.055, 0.216), (0.175, -0.045, 0.224), METAL)
    drawer.box("handle_bar", (0.175, -0.07, 0.212), (0.187, 0.07, 0.228), METAL)
    joints = [
        joint_xml("drawer_joint", "prismatic", "body", "drawer", (0, 0, 0), (1, 0, 0), 0.0, 0.22, 100, 0.5, 5.0, 0.0)
    ]
    parts = {
        "body": {"link": "body"},
        "top_surface": {
            "link": "body",
            "parent": "body",
            "region": region("support_region", {"rectangle": {"size": [0.28, 0.34]}}, (0, 0, 0.30)),
        },
        "drawer": {"link": "drawer", "parent": "body"},
        "handle": {
            "link": "drawer",
            "parent": "drawer",
            "collision": ["handle_bar", "handle_post_left", "handle_post_right"],
            "region": region(
                "contact_patch", {"box": {"size": [0.012, 0.14, 0.016]}}, (0.181, 0, 0.22), axis=[0, 1, 0], normal=[1, 0, 0]
            ),
        },
        "front_panel": {
            "link": "drawer",
            "parent": "drawer",
            "collision": ["drawer_front"],
            "region": region("contact_patch", {"rectangle": {"size": [0.126, 0.316]}}, (0.150, 0, 0.22), (0, HALF_PI, 0)),
        },
        "interior": {
            "link": "drawer",
            "parent": "drawer",
            "region": region("containment_volume", {"box": {"size": [0.252, 0.29, 0.103]}}, (0.006, 0, 0.2185)),
        },
        "drawer_bottom": {
            "link": "drawer",
            "parent": "drawer",
            "collision": ["drawer_bottom"],
            "region": region("support_region", {"rectangle": {"size": [0.252, 0.29]}}, (0.006, 0, 0.167)),
        },
    }
    write_asset(
        "drawer_cabinet",
        [body, drawer],
        joints,
        parts,
        files,
        "A 0.30 x 0.36 x 0.30 m cabinet (front +x) with one drawer (prismatic along +x, 0 closed .. 0.22 m open).",
    )


def microwave(files):
    body = Link("body", 9.0, FRICTION_FURNITURE, "rigid")
    body.box("body_bottom", (-0.16, -0.2, 0.0), (0.16, 0.2, 0.015), MW)
    body.box("body_top", (-0.16, -0.2, 0.245), (0.16, 0.2, 0.26), MW)
    body.box("body_side_left", (-0.16, 0.185, 0.015), (0.16, 0.2, 0.245), MW)
    body.box("body_side_right", (-0.16, -0.2, 0.015), (0.16, -0.185, 0.245), MW)
    body.box("body_back", (-0.16, -0.185, 0.015), (-0.145, 0.185, 0.245), MW)
    door = Link("door", 1.0, FRICTION_FURNITURE, "rigid")
    door.box("door_panel", (0.002, -0.40, 0.003), (0.022, 0.0, 0.257), GLASS)
    door.box("handle_post_low", (0.022, -0.374, 0.07), (0.035, -0.366, 0.08), SILVER)
    door.box("handle_post_high", (0.022, -0.374, 0.18), (0.035, -0.366, 0.19), SILVER)
    door.box("handle_bar", (0.035, -0.376, 0.06), (0.047, -0.364, 0.20), SILVER)
    joints = [
        joint_xml("door_joint", "revolute", "body", "door", (0.16, 0.2, 0), (0, 0, 1), 0.0, 1.9, 20, 1.0, 0.2, 0.0)
    ]
    parts = {
        "body": {"link": "body"},
        "door": {"link": "door", "parent": "body"},
        "door_panel": {
            "link": "door",
            "parent": "door",
            "collision": ["door_panel"],
            "region": region("contact_patch", {"rectangle": {"size": [0.25, 0.39]}}, (0.022, -0.2, 0.13), (0, HALF_PI, 0)),
        },
        "handle": {
            "link": "door",
            "parent": "door",
            "collision": ["handle_bar", "handle_post_low", "handle_post_high"],
            "region": region(
                "contact_patch", {"box": {"size": [0.012, 0.012, 0.14]}}, (0.041, -0.37, 0.13), axis=[0, 0, 1], normal=[1, 0, 0]
            ),
        },
        "interior": {
            "link": "body",
            "parent": "body",
            "region": region("containment_volume", {"box": {"size": [0.305, 0.37, 0.23]}}, (0.0075, 0, 0.13)),
        },
    }
    write_asset(
        "microwave",
        [body, door],
        joints,
        parts,
        files,
        "A 0.32 x 0.40 x 0.26 m microwave (front +x); the door hinges at its +y front edge (revolute about +z, 0 closed .. 1.9 rad open).",
    )


def cup(files):
    r_out, r_in, height, base = 0.035, 0.031, 0.085, 0.006
    link = Link("cup", 0.15)
    link.smooth = True
    flat_base(link, "cup_bottom", r_out, base)
    for k, piece in enumerate(ring_segments(r_in, r_out, base, height, 16)):
        link.convex(f"cup_wall_{k:02d}", piece)
    link.visual(revolve([(0.0, 0.0), (r_out, 0.0), (r_out, height), (r_in, height), (r_in, base), (0.0, base)]), (0.85, 0.3, 0.25, 1.0))
    parts = {
        "rim": {
            "link": "cup",
            "region": region("contact_patch", {"annulus": {"inner_radius": r_in, "outer_radius": r_out}}, (0, 0, height)),
        },
        "body": {
            "link": "cup",
            "region": region("contact_patch", {"cylinder_side": {"radius": r_out, "height": height}}),
        },
        "cavity": {
            "link": "cup",
            "region": region("containment_volume", {"cylinder": {"radius": r_in, "height": height - base}}, (0, 0, base)),
        },
    }
    write_asset("cup", [link], [], parts, files, "A handleless cup, 0.07 m across and 0.085 m tall, hollow (4 mm wall).")


def banana(files):
    link = Link("banana", 0.12)
    link.smooth = True
    for k, piece in enumerate(banana_collision()):
        link.convex(f"banana_{k}", piece)
    vis = banana_visual()
    link.visual(vis, (0.95, 0.83, 0.2, 1.0))
    lo, hi = vis.bounds
    parts = {
        "body": {
            "link": "banana",
            "region": region("contact_patch", {"box": {"size": list(np.round(hi - lo, 6))}}, (lo + hi) / 2),
        }
    }
    write_asset("banana", [link], [], parts, files, "A banana, about 0.17 m along its arc, lying on its side.")


def orange(files):
    link = Link("orange", 0.15)
    link.smooth = True
    link.convex("orange_hull", orange_mesh(2))
    link.visual(orange_mesh(3), (1.0, 0.55, 0.05, 1.0))
    parts = {
        "body": {
            "link": "orange",
            "region": region("contact_patch", {"sphere": {"radius": 0.037}}, (0, 0, 0.034)),
        }
    }
    write_asset("orange", [link], [], parts, files, "An orange, 0.074 m across, with a small flat base.")


#: A flat base is a centre disc of this fraction of its radius and this many sectors around it.
BASE_CENTRE_FRACTION = 0.45
BASE_SECTORS = 8


def flat_base(link, name, radius, height, rgba=None):
    """A flat-bottomed disc ``radius`` wide and ``height`` tall in pieces: a centre disc (``name``) and
    ``BASE_SECTORS`` sectors (``name_00``...). Drake's point contact takes one point per pair of geometries:
    one wide disc rocked on that point and sank into its support (a 0.22 m plate 5-7 mm into the table; a
    cup walked across the drawer into its front), while the pieces rest on points spread over the base
    (docs/generate.md). Returns the piece names."""
    centre = BASE_CENTRE_FRACTION * radius
    names = [name] + [f"{name}_{k:02d}" for k in range(BASE_SECTORS)]
    link.convex(names[0], cylinder(centre, 0.0, height, 24), rgba)
    for piece_name, piece in zip(names[1:], ring_segments(centre, radius, 0.0, height, BASE_SECTORS)):
        link.convex(piece_name, piece, rgba)
    return names


def plate(files):
    link = Link("plate", 0.3)
    base = flat_base(link, "plate_base", 0.11, 0.012, (0.96, 0.96, 0.94, 1.0))
    for k, piece in enumerate(ring_segments(0.098, 0.11, 0.012, 0.02, 16)):
        link.convex(f"plate_lip_{k:02d}", piece, (0.96, 0.96, 0.94, 1.0))
    parts = {
        "surface": {
            "link": "plate",
            "collision": base,
            "region": region("support_region", {"disc": {"radius": 0.095}}, (0, 0, 0.012)),
        }
    }
    write_asset("plate", [link], [], parts, files, "A plate, 0.22 m across, flat with a low lip.")


def box(files):
    link = Link("box", 0.12)
    link.box("box_hull", (-0.03, -0.025, 0.0), (0.03, 0.025, 0.09), (0.2, 0.45, 0.8, 1.0))
    parts = {"body": {"link": "box", "region": region("contact_patch", {"box": {"size": [0.06, 0.05, 0.09]}}, (0, 0, 0.045))}}
    write_asset("box", [link], [], parts, files, "A distractor: a 0.06 x 0.05 x 0.09 m box.")


def can(files):
    link = Link("can", 0.25)
    link.convex("can_hull", cylinder(0.033, 0.0, 0.12, 32), (0.8, 0.1, 0.1, 1.0))
    parts = {"body": {"link": "can", "region": region("contact_patch", {"cylinder_side": {"radius": 0.033, "height": 0.12}})}}
    write_asset("can", [link], [], parts, files, "A distractor: a can, 0.066 m across, 0.12 m tall.")


def bottle(files):
    link = Link("bottle", 0.3)
    colour = (0.2, 0.65, 0.4, 1.0)
    link.convex("bottle_body", cylinder(0.035, 0.0, 0.15, 32), colour)
    neck = hull(np.vstack([circle(0.035, 32, z=0.15), circle(0.013, 32, z=0.19), circle(0.013, 32, z=0.22)]))
    link.convex("bottle_neck", neck, colour)
    parts = {"body": {"link": "bottle", "region": region("contact_patch", {"cylinder_side": {"radius": 0.035, "height": 0.15}})}}
    write_asset("bottle", [link], [], parts, files, "A distractor: a bottle, 0.07 m across, 0.22 m tall.")


def main(argv) -> int:
    check = "--check" in argv
    files: dict[Path, str] = {}
    for make in (table, drawer_cabinet, microwave, cup, banana, orange, plate, box, can, bottle):
        make(files)
    if check:
        bad = [p for p, text in files.items() if not p.exists() or p.read_text() != text]
        for p in bad:
            print(f"differs: {p.relative_to(ROOT)}")
        return 1 if bad else 0
    for p, text in sorted(files.items()):
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    total = sum(len(t) for t in files.values())
    print(f"wrote {len(files)} files ({total / 1024:.0f} KiB) under {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
