"""Validation of object folders, and the importer for external objects.

An object folder holds ``object.urdf`` (meshes relative to it), optionally
``object_novisual.urdf``, and ``parts.json`` (format ``dextog-object-parts`` version 1: the
joint metadata, labelled parts with surface samples and normals in the base frame at rest, the
mass). ``import_object`` checks an external folder, copies it into the cache under a content
hash and adds the visual-free URDF when it is missing.
"""

from __future__ import annotations

import hashlib
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dextog_dist.errors import AssetError
from dextog_dist.io import atomic_directory, atomic_write_text, cache_root, read_document
from dextog_dist.urdf import read_urdf

PARTS_FORMAT = "dextog-object-parts"
PARTS_VERSION = 1
MAX_EXTENT_M = 1.0  # larger than a metre: almost surely millimetres read as metres
MIN_EXTENT_M = 0.005  # smaller than 5 mm: almost surely metres read as millimetres


class ObjectAssetError(AssetError):
    """An object folder is missing a file, is malformed, or is implausible."""


@dataclass(frozen=True)
class ObjectAsset:
    folder: Path
    urdf: Path
    urdf_novisual: Path | None
    parts: dict
    collisions: dict[str, list[Path]]  # link -> convex collision meshes
    visuals: dict[str, list[Path]]


def load_parts(path: Path) -> dict:
    doc = read_document(path, ObjectAssetError, PARTS_FORMAT, PARTS_VERSION, ("id", "mass_kg", "joint", "parts"))
    # The shapes every reader relies on, named here rather than failing later as a bare
    # AttributeError (a list where a mapping belongs).
    for key, kind in (("joint", dict), ("parts", dict), ("points", dict)):
        if key in doc and not isinstance(doc[key], kind):
            raise ObjectAssetError(f"{path}: {key!r} must be a mapping, got {type(doc[key]).__name__}")
    for group in ("parts", "points"):
        for name, lab in doc.get(group, {}).items():
            if not isinstance(lab, dict):
                raise ObjectAssetError(f"{path}: {group}.{name} must be a mapping, got {type(lab).__name__}")
    import re

    # The id names folders (the cache, datasets): a plain name only, nothing that leaves them.
    if not isinstance(doc["id"], str) or not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", doc["id"]) \
            or ".." in doc["id"]:
        raise ObjectAssetError(f"{path}: 'id' must be a plain name (letters, digits, _ . -), got {doc['id']!r}")
    mass = doc["mass_kg"]
    if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not mass > 0:
        raise ObjectAssetError(f"{path}: 'mass_kg' must be a positive number, got {mass!r}")
    return doc


def _is_convex(mesh, rel: float = 1e-3) -> bool:
    """Convex when its volume is its hull's (within ``rel``): robust to the micrometre rounding of
    mesh files, which makes exact face-plane tests fail on sliver triangles."""
    hull = mesh.convex_hull
    vol = abs(float(mesh.volume))
    return hull.volume > 0 and abs(hull.volume - vol) <= rel * hull.volume


def _check_mesh(path: Path, convex: bool = False) -> np.ndarray:
    import trimesh

    try:
        m = trimesh.load(path, force="mesh", process=False)  # processing would drop NaN vertices
    except Exception as e:
        raise ObjectAssetError(f"could not read mesh {path}: {e}") from e
    v = np.asarray(m.vertices)
    if len(v) == 0 or len(m.faces) == 0:
        raise ObjectAssetError(f"mesh {path} is empty")
    if not np.isfinite(v).all():
        raise ObjectAssetError(f"mesh {path} has non-finite vertices")
    if convex and not _is_convex(trimesh.Trimesh(v, m.faces, process=False)):
        raise ObjectAssetError(f"collision mesh {path} is not convex: give one convex piece per file "
                               "(decompose it first, e.g. with CoACD)")
    return v


def validate_object_folder(folder: Path) -> ObjectAsset:
    folder = Path(folder)
    urdf = folder / "object.urdf"
    if not urdf.is_file():
        raise ObjectAssetError(f"missing object.urdf in {folder}")
    tree = read_urdf(urdf)  # names a missing mesh file, a malformed file or a bad joint
    parts = load_parts(folder / "parts.json")
    if not tree.joints:
        raise ObjectAssetError(f"{urdf}: no movable joint (an articulated object needs one)")
    if len(tree.joints) > 1:
        raise ObjectAssetError(f"{urdf}: {len(tree.joints)} movable joints; objects with one movable joint are supported")
    (jname, child), = tree.joints.items()
    j = parts["joint"]
    for key in ("name", "type", "child", "origin", "axis", "lower", "upper", "q_one"):
        if key not in j:
            raise ObjectAssetError(f"{folder / 'parts.json'}: joint is missing {key!r}")
    if j["name"] != jname or j["child"] != child:
        raise ObjectAssetError(f"parts.json joint {j['name']!r} -> {j['child']!r} does not match the URDF's "
                               f"{jname!r} -> {child!r}")
    if tree.parent[child] is None or tree.parent[child] != "base":
        raise ObjectAssetError(f"{urdf}: the movable joint must connect link 'base' to the moving link")
    if not float(j["q_one"]) > 0 or not float(j["upper"]) > float(j["lower"]):
        raise ObjectAssetError(f"parts.json joint: need upper > lower and q_one > 0, got {j}")
    links = set(tree.links)
    for name, lab in parts["parts"].items():
        if lab.get("link") not in links:
            raise ObjectAssetError(f"part label {name!r} names no link of the URDF ({lab.get('link')!r})")
        pts, nrm = np.asarray(lab.get("points", []), float), np.asarray(lab.get("normals", []), float)
        if pts.ndim != 2 or pts.shape[1:] != (3,) or len(pts) == 0 or pts.shape != nrm.shape:
            raise ObjectAssetError(f"part label {name!r}: points and normals must be matching non-empty N,3 lists")
        if not (np.isfinite(pts).all() and np.isfinite(nrm).all()):
            raise ObjectAssetError(f"part label {name!r}: non-finite points or normals")
    for name, p in parts.get("points", {}).items():
        if p.get("link") not in links:
            raise ObjectAssetError(f"point label {name!r} names no link of the URDF ({p.get('link')!r})")
    collisions = {l: [] for l in tree.links}
    visuals = {l: [] for l in tree.links}
    verts = []
    for g in tree.collisions:
        if g.kind != "mesh":
            raise ObjectAssetError(f"link {g.link!r}: object collisions must be convex meshes, got <{g.kind}>")
        if not np.allclose(g.origin, np.eye(4)) or g.scale != (1.0, 1.0, 1.0):
            raise ObjectAssetError(f"link {g.link!r}: collision meshes must have an identity origin and scale")
        verts.append(_check_mesh(g.mesh, convex=True))
        collisions[g.link].append(g.mesh)
    for g in tree.visuals:
        if g.kind == "mesh":
            if not np.allclose(g.origin, np.eye(4)) or g.scale != (1.0, 1.0, 1.0):
                raise ObjectAssetError(f"link {g.link!r}: visual meshes must have an identity origin and scale")
            _check_mesh(g.mesh)
            visuals[g.link].append(g.mesh)
    for l in ("base", child):
        if not collisions[l]:
            raise ObjectAssetError(f"link {l!r} has no collision mesh")
    allv = np.concatenate(verts)
    extent = float((allv.max(0) - allv.min(0)).max())
    if extent > MAX_EXTENT_M or extent < MIN_EXTENT_M:
        raise ObjectAssetError(f"{folder.name}: absurd scale, the object spans {extent:.4g} m "
                               f"(allowed {MIN_EXTENT_M}-{MAX_EXTENT_M} m); are the units metres?")
    novis = folder / "object_novisual.urdf"
    return ObjectAsset(folder, urdf, novis if novis.is_file() else None, parts, collisions, visuals)


def import_object(folder: str | Path) -> Path:
    """Validate an external object folder and install it into the cache; returns its new folder."""
    src = Path(folder)
    if not src.is_dir():
        raise ObjectAssetError(f"not a folder: {src}")
    asset = validate_object_folder(src)
    h = hashlib.sha256()
    files = sorted(p for p in src.rglob("*") if p.is_file())
    for p in files:
        h.update(str(p.relative_to(src)).encode())
        h.update(p.read_bytes())
    dest = cache_root() / "objects" / "imported" / f"{asset.parts['id']}-{h.hexdigest()[:12]}"
    if not (dest / "parts.json").is_file():
        with atomic_directory(dest) as tmp:
            for p in files:
                (tmp / p.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(p, tmp / p.relative_to(src))
            if asset.urdf_novisual is None:
                root = ET.parse(tmp / "object.urdf").getroot()
                for link in root.iter("link"):
                    for v in list(link.findall("visual")):
                        link.remove(v)
                atomic_write_text(tmp / "object_novisual.urdf", ET.tostring(root, encoding="unicode"))
            validate_object_folder(tmp)
    return dest
