"""Prepares the Franka Panda from example-robot-data for both Pinocchio and Drake.

Drake rejects STL collision meshes and ignores DAE visuals, has no SRDF parser, and creates no actuators
for a URDF without ``<transmission>``. So this writes, into ``models/prepared/panda/``:

- ``meshes/collision/*.obj``: the STL collision meshes as OBJ;
- ``meshes/visual/*.gltf``: the DAE visuals as embedded glTF, rotated -90 deg about x (Drake reads glTF
  as y-up), each part decimated to about 1/16 of its triangles (quadric decimation of the part with its
  coincident vertices merged, keeping its material and smooth normals) and the parts of one material
  merged into one mesh: Drake's VTK renderer runs on Mesa's software rasteriser here, and the Panda's
  134k visual triangles in 59 parts made a 224x224 frame cost ~60 ms; collision geometry is untouched;
- ``panda.urdf``: the URDF with absolute paths to those meshes and a ``SimpleTransmission`` per joint;
- ``disabled_pairs.json``: the SRDF's disabled collision pairs (link names);
- ``manifest.json``: the inputs' digest and this preparer's version, so a second run changes nothing.

Run as ``python -m knowdemo_bridge.prepare [--force]``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from . import paths
from .robot import ARM_JOINTS, FINGER_JOINTS

#: Bump when the outputs change for the same inputs.
PREPARE_VERSION = 6

#: Visual decimation: keep this fraction of each visual part's triangles, but at least the floor (parts
#: below the floor are kept whole). At 224x224 a 1/16 Panda looks like the 1/8 one and renders ~15%
#: faster (1/32 began to blur the hand).
VISUAL_KEEP_FRACTION = 0.0625
VISUAL_MIN_FACES = 150


def _digest(files: list[Path]) -> str:
    h = hashlib.sha256()
    h.update(str(PREPARE_VERSION).encode())
    for f in sorted(files):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _inputs(src: Path) -> list[Path]:
    files = [src / "urdf" / "panda.urdf", src / "srdf" / "panda.srdf"]
    files += sorted((src / "meshes" / "collision").glob("*.stl"))
    files += sorted((src / "meshes" / "visual").glob("*.dae"))
    return files


def up_to_date(out: Path | None = None) -> bool:
    """Whether the prepared Panda exists and matches the installed example-robot-data."""
    out = out or paths.panda_dir()
    manifest = out / "manifest.json"
    if not manifest.exists() or not (out / "panda.urdf").exists():
        return False
    try:
        recorded = json.loads(manifest.read_text())
    except json.JSONDecodeError:
        return False
    src = paths.erd_panda_dir()
    return recorded.get("digest") == _digest(_inputs(src)) and all(
        (out / rel).exists() for rel in recorded.get("outputs", [])
    )


def _convert_collision(stl: Path, obj: Path) -> None:
    import trimesh

    mesh = trimesh.load(stl, force="mesh")
    obj.write_text(trimesh.exchange.obj.export_obj(mesh, include_normals=False, include_texture=False))


def _convert_visual(dae: Path, gltf: Path) -> None:
    import numpy as np
    import trimesh

    scene = trimesh.load(dae, force="scene")
    for name, mesh in list(scene.geometry.items()):
        scene.geometry[name] = _decimated(mesh)
    # Drake reads glTF as y-up and rotates it to z-up: pre-rotate by -90 deg about x to cancel.
    rot = trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0])
    scene.apply_transform(rot)
    data = trimesh.exchange.gltf.export_gltf(_merged_by_material(scene), embed_buffers=True, include_normals=True)
    gltf.write_bytes(data["model.gltf"])


def _decimated(mesh):
    """The mesh with about ``VISUAL_KEEP_FRACTION`` of its faces and its material.

    The DAE parts are triangle soups (every face has its own vertices); decimated as they are, the quadric
    decimation kept ~10% of a part's surface and the Panda rendered as scattered fragments. Merging the
    coincident vertices first keeps the surface (area within a per cent)."""
    import trimesh

    mesh = mesh.copy()
    material = getattr(mesh.visual, "material", None)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    target = max(int(len(mesh.faces) * VISUAL_KEEP_FRACTION), VISUAL_MIN_FACES)
    if len(mesh.faces) <= target:
        return mesh
    out = mesh.simplify_quadric_decimation(face_count=target)
    if material is not None:
        out.visual = trimesh.visual.TextureVisuals(material=material)
    return out


def _material_key(mesh) -> tuple:
    m = getattr(mesh.visual, "material", None)
    if m is None:
        return ("none",)
    color = getattr(m, "main_color", None)
    return (
        type(m).__name__,
        None if color is None else tuple(int(c) for c in color),
        *(getattr(m, k, None) for k in ("metallicFactor", "roughnessFactor", "doubleSided", "alphaMode")),
    )


def _merged_by_material(scene):
    """The scene's parts (each posed by its node) concatenated into one mesh per material: the renderer
    pays per part (VTK actor), and a link's parts that share a material render the same pixels merged."""
    import trimesh

    groups: dict = {}
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        part = scene.geometry[name].copy()
        part.apply_transform(transform)
        groups.setdefault(_material_key(part), []).append(part)
    out = trimesh.Scene()
    for parts in groups.values():
        merged = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
        material = getattr(parts[0].visual, "material", None)
        if material is not None:
            merged.visual = trimesh.visual.TextureVisuals(material=material)
        out.add_geometry(merged)
    return out


def _disabled_pairs(srdf: Path) -> list[list[str]]:
    root = ET.parse(srdf).getroot()
    pairs = []
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        if a and b:
            pairs.append(sorted([a, b]))
    return sorted(pairs)


def _write_urdf(src_urdf: Path, out: Path) -> None:
    tree = ET.parse(src_urdf)
    root = tree.getroot()
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        name = Path(filename).stem
        if "/collision/" in filename:
            mesh.set("filename", str(out / "meshes" / "collision" / f"{name}.obj"))
        elif "/visual/" in filename:
            mesh.set("filename", str(out / "meshes" / "visual" / f"{name}.gltf"))
    # Drake warns about every <safety_controller>; the limits it repeats are in <limit>.
    for joint_el in root.iter("joint"):
        for sc in joint_el.findall("safety_controller"):
            joint_el.remove(sc)
    for joint in ARM_JOINTS + FINGER_JOINTS:
        tr = ET.SubElement(root, "transmission", name=f"{joint}_tran")
        ET.SubElement(tr, "type").text = "transmission_interface/SimpleTransmission"
        j = ET.SubElement(tr, "joint", name=joint)
        ET.SubElement(j, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
        act = ET.SubElement(tr, "actuator", name=f"{joint}_motor")
        ET.SubElement(act, "mechanicalReduction").text = "1"
    ET.indent(tree)
    tree.write(out / "panda.urdf", encoding="unicode", xml_declaration=True)


def prepare(out: Path | None = None, force: bool = False) -> dict:
    """Prepares the Panda into ``out`` (default ``models/prepared/panda``); returns a report dict.

    Writes into a temporary sibling folder and renames it into place, so an interrupted run never leaves
    a half-prepared model behind.
    """
    out = (out or paths.panda_dir()).resolve()
    if not force and up_to_date(out):
        return {"status": "up to date", "path": str(out)}
    src = paths.erd_panda_dir()
    inputs = _inputs(src)
    for f in inputs[:2]:
        paths.require(f, "example-robot-data's Panda")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".panda-", dir=out.parent))
    try:
        (tmp / "meshes" / "collision").mkdir(parents=True)
        (tmp / "meshes" / "visual").mkdir(parents=True)
        outputs = ["panda.urdf", "disabled_pairs.json"]
        for stl in sorted((src / "meshes" / "collision").glob("*.stl")):
            _convert_collision(stl, tmp / "meshes" / "collision" / f"{stl.stem}.obj")
            outputs.append(f"meshes/collision/{stl.stem}.obj")
        for dae in sorted((src / "meshes" / "visual").glob("*.dae")):
            _convert_visual(dae, tmp / "meshes" / "visual" / f"{dae.stem}.gltf")
            outputs.append(f"meshes/visual/{dae.stem}.gltf")
        # Mesh paths point at the final location.
        _write_urdf(src / "urdf" / "panda.urdf", tmp)
        text = (tmp / "panda.urdf").read_text().replace(str(tmp), str(out))
        (tmp / "panda.urdf").write_text(text)
        pairs = _disabled_pairs(src / "srdf" / "panda.srdf")
        (tmp / "disabled_pairs.json").write_text(json.dumps(pairs, indent=1))
        manifest = {"digest": _digest(inputs), "version": PREPARE_VERSION, "outputs": sorted(outputs)}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1))
        if out.exists():
            shutil.rmtree(out)
        tmp.chmod(0o755)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"status": "prepared", "path": str(out), "disabled_pairs": len(pairs)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--force", action="store_true", help="prepare again even if up to date")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default models/prepared/panda)")
    args = parser.parse_args(argv)
    try:
        report = prepare(args.out, args.force)
    except Exception as exc:  # noqa: BLE001 - a CLI: report and exit non-zero
        print(f"error: preparing the Panda failed: {exc}", file=sys.stderr)
        return 1
    print(f"panda model: {report['status']} ({report['path']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
