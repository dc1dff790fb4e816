"""Validation of object folders, and the importer for external objects.

An object folder holds ``object.urdf`` (meshes relative to it), optionally
``object_novisual.urdf``, and ``parts.json`` (format ``dextog-object-parts`` version 1: the
joint metadata, labelled parts with surface samples and normals in the base frame at rest, the
mass). ``import_object`` checks an external folder, copies it into the cache under a content
hash and adds the visual-free URDF when it is missing, and registers its id (``registered_object``)
so that the id works wherever a generated object's does.
"""

from __future__ import annotations

import hashlib
import re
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
# Labelled samples lie on their link's collision surface; a tenth of them farther than this is a
# unit or frame mistake (millimetres on metre meshes, the child's frame instead of the base's).
LABEL_TOLERANCE_M = 0.003
_PLAIN_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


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
    check_object_id(doc["id"], f"{path}: 'id'")
    mass = doc["mass_kg"]
    if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not mass > 0:
        raise ObjectAssetError(f"{path}: 'mass_kg' must be a positive number, got {mass!r}")
    return doc


def check_object_id(obj_id, what: str) -> str:
    """The id names folders (the cache, datasets): a plain name only, nothing that leaves them."""
    if not isinstance(obj_id, str) or not _PLAIN_ID.fullmatch(obj_id) or ".." in obj_id:
        raise ObjectAssetError(f"{what} must be a plain name (letters, digits, _ . -), got {obj_id!r}")
    return obj_id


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
    _check_joint_against_urdf(urdf, folder / "parts.json", j)
    _check_inertial_masses(urdf)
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
    _check_labels_on_surface(folder / "parts.json", parts, child, collisions)
    _check_task_labels(folder / "parts.json", parts)
    novis = folder / "object_novisual.urdf"
    return ObjectAsset(folder, urdf, novis if novis.is_file() else None, parts, collisions, visuals)


def _vector(text: str | None, default: str, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in (text if text is not None else default).split()])
    except ValueError:
        raise ObjectAssetError(f"{what}: not numbers: {text!r}") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ObjectAssetError(f"{what}: expected 3 finite numbers, got {text!r}")
    return v


def _check_joint_against_urdf(urdf: Path, parts_path: Path, j: dict) -> None:
    """parts.json's joint is what every model reads; the URDF's is what the simulator moves: a
    zero axis, or an axis, origin or type that differs between them, is refused."""
    el = next(e for e in ET.parse(urdf).getroot().findall("joint") if e.get("name") == j["name"])
    what = f"{urdf}: joint {j['name']!r}"
    ax = el.find("axis")
    u_axis = _vector(None if ax is None else ax.get("xyz"), "1 0 0", f"{what} <axis xyz>")
    o = el.find("origin")
    u_origin = _vector(None if o is None else o.get("xyz"), "0 0 0", f"{what} <origin xyz>")
    if o is not None and np.abs(_vector(o.get("rpy"), "0 0 0", f"{what} <origin rpy>")).max() > 1e-9:
        raise ObjectAssetError(f"{what}: the joint origin must not rotate (rpy 0 0 0): the moving link's "
                               "frame is the base's, moved to the joint")
    try:
        p_axis = np.asarray(j["axis"], float).reshape(3)
        p_origin = np.asarray(j["origin"], float).reshape(3)
    except (TypeError, ValueError):
        raise ObjectAssetError(f"{parts_path}: joint 'axis' and 'origin' must be 3 numbers each, "
                               f"got {j['axis']!r}, {j['origin']!r}") from None
    if not np.linalg.norm(u_axis) > 1e-9:
        raise ObjectAssetError(f"{what}: <axis xyz> is zero")
    if abs(np.linalg.norm(p_axis) - 1) > 1e-3:
        raise ObjectAssetError(f"{parts_path}: joint 'axis' must be a unit vector, got {j['axis']} "
                               f"(length {np.linalg.norm(p_axis):.4g})")
    cos = float(u_axis @ p_axis / np.linalg.norm(u_axis))
    if cos < 0.999:
        raise ObjectAssetError(f"{parts_path}: joint 'axis' {j['axis']} is not the URDF's <axis xyz> "
                               f"{u_axis.tolist()} ({np.degrees(np.arccos(np.clip(cos, -1, 1))):.1f} degrees apart)")
    if np.abs(u_origin - p_origin).max() > 1e-5:
        raise ObjectAssetError(f"{parts_path}: joint 'origin' {j['origin']} is not the URDF's <origin xyz> "
                               f"{u_origin.tolist()}")
    kinds = {"revolute": ("revolute", "continuous"), "prismatic": ("prismatic",)}
    if el.get("type") not in kinds.get(j["type"], ()):
        raise ObjectAssetError(f"{parts_path}: joint 'type' {j['type']!r} does not match the URDF's {el.get('type')!r}")


def _check_inertial_masses(urdf: Path) -> None:
    for link in ET.parse(urdf).getroot().findall("link"):
        m = link.find("inertial/mass")
        if m is None:
            continue
        try:
            value = float(m.get("value", "nan"))
        except ValueError:
            value = float("nan")
        if not value > 0 or not np.isfinite(value):
            raise ObjectAssetError(f"{urdf}: link {link.get('name')!r} <inertial><mass value> must be a positive "
                                   f"number, got {m.get('value')!r}")


def _check_labels_on_surface(parts_path: Path, parts: dict, child: str, collisions: dict) -> None:
    """Labelled samples are base-frame points at rest on their link's collision surface: one
    read in other units or in the child's frame lies far from it, and every rule reading it
    would silently never pass."""
    import trimesh

    from dextog_dist.objects.sdf import convex_planes

    offsets = {"base": np.zeros(3), child: np.asarray(parts["joint"]["origin"], float)}
    planes = {l: [convex_planes(trimesh.load(p, force="mesh").apply_translation(offsets[l])) for p in paths]
              for l, paths in collisions.items() if l in offsets}

    def distance(points: np.ndarray, link: str) -> np.ndarray:
        # Per piece the largest face-plane distance: exact inside and on the surface, a lower
        # bound outside (enough to tell micrometres from centimetres).
        # Points inside the link count as on it (a point label such as the cap centre is inside).
        per = [np.max(points @ n.T - d, axis=1) for n, d, _, _ in planes[link]]
        return np.maximum(np.min(np.stack(per), axis=0), 0.0)

    for name, lab in parts["parts"].items():
        d = distance(np.asarray(lab["points"], float), lab["link"])
        far = float(np.quantile(d, 0.9))
        if far > LABEL_TOLERANCE_M:
            raise ObjectAssetError(f"{parts_path}: parts.{name}.points lie {1000 * far:.3g} mm from link "
                                   f"{lab['link']!r}'s collision surface (90th percentile; at most "
                                   f"{1000 * LABEL_TOLERANCE_M:g} mm): are they in metres, in the base frame at rest?")
    for name, p in parts.get("points", {}).items():
        pos = np.asarray(p.get("position", []), float)
        if pos.shape != (3,) or not np.isfinite(pos).all():
            raise ObjectAssetError(f"{parts_path}: points.{name}.position must be 3 finite numbers")
        d = float(distance(pos[None], p["link"])[0])
        if d > LABEL_TOLERANCE_M:  # a point label (the cap centre) lies in or on its link
            raise ObjectAssetError(f"{parts_path}: points.{name}.position lies {1000 * d:.3g} mm outside link "
                                   f"{p['link']!r} (at most {1000 * LABEL_TOLERANCE_M:g} mm): metres, base frame at rest?")


def _check_task_labels(parts_path: Path, parts: dict) -> None:
    """An object of a known family must carry what its task's rule reads."""
    from dextog_dist.objects.families import FAMILIES
    from dextog_dist.tasks import FAMILY_TASK, TASKS

    family = parts.get("family")
    if family not in FAMILIES:
        return
    task = TASKS[FAMILY_TASK[family]]
    have = set(parts["parts"]) | set(parts.get("points", {}))
    missing = [l for l in task.affordance_parts if l not in have]
    if missing:
        raise ObjectAssetError(f"{parts_path}: a {family} needs the labels {list(task.affordance_parts)} for "
                               f"{task.id}; missing {missing} (labels here: {sorted(have) or 'none'})")


# ------------------------------------------------------------------ the id registry
def _registry() -> Path:
    return cache_root() / "objects" / "imported" / "ids"


def generated_id(obj_id: str) -> bool:
    """Whether an id has the form of a generated object's (FAMILY_SEED, e.g. bottle_003)."""
    from dextog_dist.objects.families import FAMILIES

    family, _, seed = obj_id.rpartition("_")
    return family in FAMILIES and seed.isdigit()


def register_object(obj_id: str, folder: Path) -> Path | None:
    """Make ``obj_id`` name ``folder`` (the latest import of an id wins); returns the folder the
    id named before, if another. Generated ids are refused: they name the benchmark's objects."""
    check_object_id(obj_id, "object id")
    if generated_id(obj_id):
        raise ObjectAssetError(f"object id {obj_id!r} has the form of a generated object's (FAMILY_SEED); "
                               "give the object another id")
    before = registered_object(obj_id)
    atomic_write_text(_registry() / obj_id, str(Path(folder).resolve()) + "\n")
    return before if before is not None and before != Path(folder).resolve() else None


def registered_object(obj_id: str) -> Path | None:
    """The folder an imported object's id names, or None (not a plain name, or not registered)."""
    if not isinstance(obj_id, str) or not _PLAIN_ID.fullmatch(obj_id) or ".." in obj_id:
        return None
    entry = _registry() / obj_id
    if not entry.is_file():
        return None
    folder = Path(entry.read_text().strip())
    return folder if (folder / "parts.json").is_file() else None


def import_object(folder: str | Path) -> Path:
    """Validate an external object folder and install it into the cache; returns its new folder.

    The id of an object imported before (``loop.objects`` may list ids) returns its folder. A
    PartNet-Mobility folder is refused with the command that converts it."""
    src = Path(folder)
    if not src.is_dir():
        known = registered_object(str(folder))
        if known is not None:
            return known
        raise ObjectAssetError(f"not a folder nor an imported object's id: {src}")
    if (src / "mobility.urdf").is_file() and not (src / "object.urdf").is_file():
        raise ObjectAssetError(f"{src} is a PartNet-Mobility folder (mobility.urdf): convert it with "
                               f"`dextog objects import-partnet {src} --family FAMILY`")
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
    if not generated_id(asset.parts["id"]):  # a copy of a generated object is known by its folder
        register_object(asset.parts["id"], dest)
    return dest
