"""Read the geometry and tree of a URDF: link visuals and collisions, and each link's parent.

Only what the hand and object models need, read with ElementTree. (pytorch-kinematics reads the joints; its
vendored urdf_parser_py warns on legal attributes and breaks on Python 3.10+ when printed, and
SAPIEN's loader needs a scene, so neither is a good geometry reader here.)
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dextog_dist.errors import AssetError


@dataclass(frozen=True)
class UrdfGeom:
    link: str
    kind: str  # "box" | "sphere" | "capsule" | "cylinder" | "mesh"
    origin: np.ndarray  # [4, 4] geometry frame in the link frame
    size: tuple[float, ...]  # box: full extents; sphere: (r,); capsule/cylinder: (r, length)
    mesh: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class UrdfTree:
    links: tuple[str, ...]
    parent: dict[str, str | None]  # link -> parent link
    joints: dict[str, str]  # movable joint -> child link
    visuals: tuple[UrdfGeom, ...]
    collisions: tuple[UrdfGeom, ...]


def rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _floats(s: str | None, n: int, default: float, what: str) -> tuple[float, ...]:
    if s is None:
        return (default,) * n
    try:
        v = tuple(float(x) for x in s.split())
    except ValueError as e:
        raise AssetError(f"{what}: not numbers: {s!r}") from e
    if len(v) != n or not np.isfinite(v).all():
        raise AssetError(f"{what}: expected {n} finite numbers, got {s!r}")
    return v


def _geom(el: ET.Element, link: str, base: Path) -> UrdfGeom | None:
    o = el.find("origin")
    T = np.eye(4)
    if o is not None:
        T[:3, :3] = rpy_matrix(_floats(o.get("rpy"), 3, 0.0, f"{link} origin rpy"))
        T[:3, 3] = _floats(o.get("xyz"), 3, 0.0, f"{link} origin xyz")
    g = el.find("geometry")
    if g is None or len(g) == 0:
        raise AssetError(f"link {link!r}: a <{el.tag}> has no geometry")
    shape = g[0]
    if shape.tag == "box":
        return UrdfGeom(link, "box", T, _floats(shape.get("size"), 3, 0.0, f"{link} box size"))
    if shape.tag == "sphere":
        return UrdfGeom(link, "sphere", T, _floats(shape.get("radius"), 1, 0.0, f"{link} sphere"))
    if shape.tag in ("capsule", "cylinder"):
        r = _floats(shape.get("radius"), 1, 0.0, f"{link} {shape.tag} radius")
        length = _floats(shape.get("length"), 1, 0.0, f"{link} {shape.tag} length")
        return UrdfGeom(link, shape.tag, T, (r[0], length[0]))
    if shape.tag == "mesh":
        fn = shape.get("filename", "").removeprefix("file://")
        p = Path(fn) if Path(fn).is_absolute() else base / fn
        if not p.is_file():
            raise AssetError(f"link {link!r}: mesh file not found: {p}")
        scale = _floats(shape.get("scale"), 3, 1.0, f"{link} mesh scale")
        return UrdfGeom(link, "mesh", T, (), p, scale)  # type: ignore[arg-type]
    raise AssetError(f"link {link!r}: unsupported geometry <{shape.tag}>")


def read_urdf(path: Path) -> UrdfTree:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise AssetError(f"malformed URDF {path}: {e}") from e
    links = tuple(l.get("name") for l in root.findall("link"))
    parent: dict[str, str | None] = {l: None for l in links}
    joints = {}
    for j in root.findall("joint"):
        p, c = j.find("parent"), j.find("child")
        if p is None or c is None or p.get("link") not in parent or c.get("link") not in parent:
            raise AssetError(f"{path}: joint {j.get('name')!r} names a missing parent or child link")
        parent[c.get("link")] = p.get("link")
        if j.get("type") != "fixed":
            joints[j.get("name")] = c.get("link")
    visuals, collisions = [], []
    for l in root.findall("link"):
        for v in l.findall("visual"):
            visuals.append(_geom(v, l.get("name"), path.parent))
        for c in l.findall("collision"):
            collisions.append(_geom(c, l.get("name"), path.parent))
    return UrdfTree(links, parent, joints, tuple(visuals), tuple(collisions))
