"""Write a Blueprint as an object folder: URDF (+ visual-free), meshes, convex hulls, parts.json.

Folder layout (also what the importer accepts for external objects)::

    <id>/object.urdf            visuals + collisions (one convex hull per piece)
    <id>/object_novisual.urdf   collisions only (SAPIEN without a render device)
    <id>/meshes/<link>.obj      visual mesh of each link
    <id>/meshes/<link>_<k>.obj  convex collision pieces
    <id>/parts.json             labels, joint metadata, mass (see PARTS_FORMAT)

Files are byte-identical for the same family and seed: our own OBJ writer with fixed precision,
JSON with sorted keys and rounded floats.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from dextog_dist.io import atomic_directory, atomic_write_text, cache_root
from dextog_dist.objects.blueprint import BASE, Blueprint
from dextog_dist.objects.sdf import convex_planes, inside_convex
from dextog_dist.objects.validate import PARTS_FORMAT, PARTS_VERSION

GENERATOR_VERSION = "4"  # bump when any family's output changes: cached objects are rebuilt
LABEL_POINTS = 256  # surface samples per labelled part
_DIGITS = 6  # decimals in files (micrometres)
EXPOSED_STEP = 2e-4  # m: how far outward a surface sample is probed to decide it is exposed


def obj_text(vertices: np.ndarray, faces: np.ndarray) -> str:
    lines = [f"v {x:.{_DIGITS}f} {y:.{_DIGITS}f} {z:.{_DIGITS}f}" for x, y, z in np.asarray(vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces)]
    return "\n".join(lines) + "\n"


def _round(x):
    return np.round(np.asarray(x, dtype=float), _DIGITS).tolist()


def _fmt(v) -> str:
    return " ".join(f"{float(x):.{_DIGITS}g}" for x in v)


def inside_any(points: np.ndarray, meshes: list, tol: float = 1e-7) -> np.ndarray:
    """True where a point is strictly inside at least one convex mesh."""
    return inside_convex(points, [convex_planes(m) for m in meshes], tol)


def label_samples(bp: Blueprint, label, n: int = LABEL_POINTS, seed: int = 0):
    """Points and outward normals on a labelled surface, in the base frame at rest (q = 0).

    Faces of the part's pieces facing ``label.direction``, area-weighted, keeping only samples
    on the object's outer surface (not buried inside another piece).
    """
    import trimesh

    offset = np.zeros(3) if label.link == BASE else np.asarray(bp.joint.origin)
    pieces = [p.mesh for p in bp.links[label.link] if p.part == label.part]
    if not pieces:
        raise ValueError(f"{bp.object_id}: label {label.name!r} names no piece of part {label.part!r}")
    tri, nrm = [], []
    for m in pieces:
        fn = np.asarray(m.face_normals)
        keep = np.ones(len(fn), bool) if label.direction is None else fn @ np.asarray(label.direction) >= label.min_cos
        tri.append(np.asarray(m.triangles)[keep])
        nrm.append(fn[keep])
    tri, nrm = np.concatenate(tri), np.concatenate(nrm)
    if len(tri) == 0:
        raise ValueError(f"{bp.object_id}: label {label.name!r} selects no faces")
    surf = trimesh.Trimesh(tri.reshape(-1, 3), np.arange(len(tri) * 3).reshape(-1, 3), process=False)
    others = [p.mesh.copy().apply_translation(np.zeros(3) if l == BASE else bp.joint.origin)
              for l, ps in bp.links.items() for p in ps if p.mesh not in pieces]
    pts, face = trimesh.sample.sample_surface(surf, 4 * n, seed=seed)
    pts = np.asarray(pts) + offset
    # Exposed: a small step outward stays out of every other piece (a face pressed against
    # another piece, like a cap's underside on the neck, is not a surface anyone can touch).
    exposed = ~inside_any(pts + EXPOSED_STEP * nrm[face], others, tol=0.0)
    pts, normals = pts[exposed][:n], nrm[face][exposed][:n]
    if len(pts) < n // 4:
        raise ValueError(f"{bp.object_id}: label {label.name!r} is mostly covered by other pieces")
    return pts, normals


def _link_mass(bp: Blueprint) -> dict[str, float]:
    vol = {l: sum(p.mesh.volume for p in ps) for l, ps in bp.links.items()}
    total = sum(vol.values())
    return {l: bp.mass_kg * v / total for l, v in vol.items()}


def urdf_xml(bp: Blueprint, visual: bool) -> str:
    import trimesh

    robot = ET.Element("robot", name=bp.object_id)
    masses = _link_mass(bp)
    for link, pieces in bp.links.items():
        el = ET.SubElement(robot, "link", name=link)
        merged = trimesh.util.concatenate([p.mesh for p in pieces])
        vol = sum(p.mesh.volume for p in pieces)
        merged.density = masses[link] / vol
        com = np.asarray(merged.center_mass)
        I = np.asarray(merged.moment_inertia) * (masses[link] / max(merged.mass, 1e-12))
        inertial = ET.SubElement(el, "inertial")
        ET.SubElement(inertial, "origin", xyz=_fmt(com), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{masses[link]:.{_DIGITS}g}")
        ET.SubElement(inertial, "inertia", ixx=f"{max(I[0, 0], 1e-9):.6g}", iyy=f"{max(I[1, 1], 1e-9):.6g}",
                      izz=f"{max(I[2, 2], 1e-9):.6g}", ixy=f"{I[0, 1]:.6g}", ixz=f"{I[0, 2]:.6g}", iyz=f"{I[1, 2]:.6g}")
        if visual:
            v = ET.SubElement(el, "visual")
            ET.SubElement(ET.SubElement(v, "geometry"), "mesh", filename=f"meshes/{link}.obj")
        for k in range(len(pieces)):
            c = ET.SubElement(el, "collision")
            ET.SubElement(ET.SubElement(c, "geometry"), "mesh", filename=f"meshes/{link}_{k}.obj")
    j = bp.joint
    el = ET.SubElement(robot, "joint", name=f"{j.child}_joint", type=j.type)
    ET.SubElement(el, "parent", link=BASE)
    ET.SubElement(el, "child", link=j.child)
    ET.SubElement(el, "origin", xyz=_fmt(j.origin), rpy="0 0 0")
    ET.SubElement(el, "axis", xyz=_fmt(j.axis))
    ET.SubElement(el, "limit", lower="0", upper=f"{j.upper:.{_DIGITS}g}", effort="5", velocity="10")
    ET.SubElement(el, "dynamics", damping=f"{j.damping:.4g}")
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def parts_document(bp: Blueprint) -> dict:
    j = bp.joint
    parts = {}
    for label in bp.surfaces:
        pts, nrm = label_samples(bp, label)
        mean = nrm.mean(0)
        parts[label.name] = {"link": label.link, "part": label.part, "points": _round(pts), "normals": _round(nrm),
                             "mean_normal": _round(mean / np.linalg.norm(mean))}
    offsets = {BASE: np.zeros(3), j.child: np.asarray(j.origin)}
    points = {pl.name: {"link": pl.link, "position": _round(np.asarray(pl.position) + offsets[pl.link])}
              for pl in bp.points}
    return {
        "format": PARTS_FORMAT, "version": PARTS_VERSION, "id": bp.object_id, "family": bp.family, "seed": bp.seed,
        "generator_version": GENERATOR_VERSION, "frame": "object base frame at rest (q = 0), metres",
        "mass_kg": bp.mass_kg, "params_mm": {k: (round(v, 4) if isinstance(v, float) else v)
                                             for k, v in bp.params_mm.items()},
        "joint": {"name": f"{j.child}_joint", "type": j.type, "parent": BASE, "child": j.child,
                  "origin": _round(j.origin), "axis": _round(j.axis), "lower": 0.0, "upper": round(j.upper, _DIGITS),
                  "q_one": round(j.q_one, _DIGITS), "theta": "clip(q / q_one, 0, 1)", "stiffness": j.stiffness},
        "parts": parts, "points": points,
    }


def write_object(bp: Blueprint, folder: Path) -> Path:
    """Write every file of the object into ``folder`` (which must be new or empty)."""
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    import trimesh

    for link, pieces in bp.links.items():
        merged = trimesh.util.concatenate([p.mesh for p in pieces])
        atomic_write_text(folder / "meshes" / f"{link}.obj", obj_text(merged.vertices, merged.faces))
        for k, p in enumerate(pieces):
            atomic_write_text(folder / "meshes" / f"{link}_{k}.obj", obj_text(p.mesh.vertices, p.mesh.faces))
    atomic_write_text(folder / "object.urdf", urdf_xml(bp, visual=True))
    atomic_write_text(folder / "object_novisual.urdf", urdf_xml(bp, visual=False))
    atomic_write_text(folder / "parts.json", json.dumps(parts_document(bp), indent=1, sort_keys=True) + "\n")
    return folder


def objects_cache() -> Path:
    return cache_root() / "objects" / f"gen{GENERATOR_VERSION}"


def generated_object(family: str, seed: int) -> Path:
    """The folder of a generated object, built on first use into the cache."""
    from dextog_dist.objects.families import blueprint

    bp = blueprint(family, seed)
    folder = objects_cache() / bp.object_id
    if not (folder / "parts.json").is_file():
        with atomic_directory(folder) as tmp:
            write_object(bp, tmp)
    return folder
