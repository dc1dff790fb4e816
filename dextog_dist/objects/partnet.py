"""PartNet-Mobility folders -> object folders (``dextog objects import-partnet``).

A PartNet-Mobility object (the set SAPIEN, ManiSkill, DexArt and UniDexGrasp++ use) is
``mobility.urdf`` over ``textured_objs/*.obj`` (optionally ``*_vhacd.obj`` decompositions beside
them), ``semantics.txt`` (``link joint_kind label`` per line) and, in newer releases,
``mobility_v2.json`` (per part: name, joint, axis, limits). Its meshes are in a y-up frame scaled
to about a unit box; only the root's fixed joint turns them z-up; a cap that screws is modelled
as a prismatic joint to an empty helper link and a continuous joint under it.

The importer keeps the one joint the family's task needs (every other joint is frozen at its
modelled value, so a helper chain collapses into the base), turns and places the object in the
family's natural rest pose (the conventions of ``objects/families.py``), scales it to a real size,
builds convex collision pieces (CoACD, cached by mesh hash, or the folder's V-HACD hulls), cleans
the visual meshes, labels the parts the task's rule reads, and writes an object folder that
``validate_object_folder`` accepts, registered under its id.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dextog_dist.io import atomic_directory, atomic_write_bytes, atomic_write_text, cache_root
from dextog_dist.objects.blueprint import BASE, Blueprint, JointDef, Piece, PointLabel, SurfaceLabel
from dextog_dist.objects.export import obj_text, write_object
from dextog_dist.objects.families import ON_SIDE
from dextog_dist.objects.validate import (ObjectAssetError, check_object_id, generated_id, register_object,
                                          validate_object_folder)
from dextog_dist.urdf import rpy_matrix

IMPORTER_VERSION = "1"  # bump when the output for the same inputs changes: imports are rebuilt
COACD_SETTINGS = {"threshold": 0.05, "preprocess_mode": "auto", "max_convex_hull": 16, "seed": 0}
COLLISIONS = ("coacd", "vhacd")
MIN_PIECE_VOLUME = 1e-10  # m^3 (a 0.5 mm cube): slivers a decomposition leaves are dropped
VISUAL_GAP_TOLERANCE_M = 0.002  # visual vs collision surface: beyond it, the import says so


@dataclass(frozen=True)
class FamilyImport:
    """How one family's objects are imported: which joint, which rest pose, which labels."""

    joint_type: str  # the task's joint: revolute | prismatic
    moving_names: tuple[str, ...]  # PartNet part names that may be the moving part
    size_mm: float  # default largest extent at rest
    mass_kg: float
    stiffness: float  # the return spring the task envs use (families.py)
    damping: float
    max_travel: float | None  # rad or m (after scaling): rest that far from the closing limit
    surfaces: tuple[tuple[str, str, tuple[float, float, float] | None, float], ...]  # name, side, dir, cos
    points: tuple[str, ...] = ()


FAMILY_IMPORT = {
    "bottle": FamilyImport("revolute", ("lid", "cap", "rotation_lid", "screw_cap", "bottle_cap"), 200, 0.3, 0.0, 0.01,
                           None, (("cap_surface", "moving", None, 0.8),), ("cap_centre",)),
    "stapler": FamilyImport("revolute", ("lid", "arm", "stapler_lid", "top", "lever", "stapler_arm"), 150, 0.3, 0.2,
                            0.05, np.deg2rad(8),
                            (("top_surface", "moving", tuple(ON_SIDE @ (0.0, 0.0, 1.0)), 0.7),
                             ("bottom_surface", "base", tuple(ON_SIDE @ (0.0, 0.0, -1.0)), 0.9))),
    "spray_press": FamilyImport("prismatic", ("head", "pressing_lid", "pump_head", "button", "lid", "nozzle"), 180,
                                0.3, 20.0, 0.05, 0.008, (("button_top_surface", "moving", (0.0, 0.0, 1.0), 0.9),)),
    "spray_trigger": FamilyImport("revolute", ("trigger", "handle", "lever"), 260, 0.3, 0.3, 0.05, np.deg2rad(18),
                                  (("trigger_outer_surface", "moving", (1.0, 0.0, 0.0), 0.6),)),
    "pen": FamilyImport("prismatic", ("button", "pen_button", "push_button", "clicker"), 140, 0.1, 5.0, 0.05, 0.004,
                        (("button_top_surface", "moving", (1.0, 0.0, 0.0), 0.9),)),
}


class PartNetError(ObjectAssetError):
    """A PartNet-Mobility folder is missing a file, is malformed, or cannot be converted as asked."""


# ------------------------------------------------------------------------------ reading
@dataclass
class _Geom:
    mesh: Path
    origin: np.ndarray  # 4x4 in the link frame
    scale: np.ndarray
    name: str = ""


@dataclass
class _Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # 4x4: child frame in the parent frame at q = 0
    axis: np.ndarray  # in the child (joint) frame
    lower: float | None
    upper: float | None


@dataclass
class _Source:
    folder: Path
    urdf: Path
    links: dict[str, list[_Geom]]  # visuals
    collisions: dict[str, list[_Geom]]
    joints: dict[str, _Joint]  # by name
    semantics: dict[str, str]  # link -> part label
    mobility: list | None = None
    rest: dict[str, np.ndarray] = field(default_factory=dict)  # link -> 4x4 at q = 0 in the root frame


def _floats(text: str | None, default: str, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in (text if text is not None else default).split()])
    except ValueError:
        raise PartNetError(f"{what}: not numbers: {text!r}") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise PartNetError(f"{what}: expected 3 finite numbers, got {text!r}")
    return v


def _transform(el: ET.Element | None, what: str) -> np.ndarray:
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = rpy_matrix(_floats(el.get("rpy"), "0 0 0", f"{what} rpy"))
        T[:3, 3] = _floats(el.get("xyz"), "0 0 0", f"{what} xyz")
    return T


def _geoms(link: ET.Element, tag: str, folder: Path, urdf: Path) -> list[_Geom]:
    out = []
    for g in link.findall(tag):
        mesh = g.find("geometry/mesh")
        if mesh is None:
            continue  # primitives in a PartNet file are rare; the meshes carry the shape
        fn = mesh.get("filename", "").removeprefix("file://")
        path = Path(fn) if Path(fn).is_absolute() else folder / fn
        if not path.is_file():
            raise PartNetError(f"{urdf}: link {link.get('name')!r} <{tag}> mesh file not found: {path}")
        out.append(_Geom(path, _transform(g.find("origin"), f"{urdf}: link {link.get('name')!r} <{tag}> origin"),
                         _floats(mesh.get("scale"), "1 1 1", f"{urdf}: link {link.get('name')!r} mesh scale"),
                         g.get("name", "")))
    return out


def read_partnet(folder: Path) -> _Source:
    folder = Path(folder)
    urdf = folder / "mobility.urdf"
    if not urdf.is_file():
        raise PartNetError(f"{folder}: no mobility.urdf (not a PartNet-Mobility folder)")
    try:
        root = ET.parse(urdf).getroot()
    except ET.ParseError as e:
        raise PartNetError(f"malformed URDF {urdf}: {e}") from e
    links = {l.get("name"): _geoms(l, "visual", folder, urdf) for l in root.findall("link")}
    collisions = {l.get("name"): _geoms(l, "collision", folder, urdf) for l in root.findall("link")}
    joints = {}
    for j in root.findall("joint"):
        name, p, c = j.get("name"), j.find("parent"), j.find("child")
        if p is None or c is None or p.get("link") not in links or c.get("link") not in links:
            raise PartNetError(f"{urdf}: joint {name!r} names a missing parent or child link")
        ax = j.find("axis")
        lim = j.find("limit")

        def bound(key):
            if lim is None or lim.get(key) is None:
                return None
            try:
                return float(lim.get(key))
            except ValueError:
                raise PartNetError(f"{urdf}: joint {name!r} <limit {key}> is not a number: {lim.get(key)!r}") from None

        joints[name] = _Joint(name, j.get("type", ""), p.get("link"), c.get("link"),
                              _transform(j.find("origin"), f"{urdf}: joint {name!r} origin"),
                              _floats(None if ax is None else ax.get("xyz"), "1 0 0", f"{urdf}: joint {name!r} axis"),
                              bound("lower"), bound("upper"))
    src = _Source(folder, urdf, links, collisions, joints, _read_semantics(folder, links), _read_mobility(folder))
    children = {j.child for j in joints.values()}
    roots = [l for l in links if l not in children]
    if len(roots) != 1:
        raise PartNetError(f"{urdf}: expected one root link, found {roots}")
    # Rest poses: every joint at 0, the meshes as modelled.
    def place(link, T):
        src.rest[link] = T
        for j in joints.values():
            if j.parent == link:
                place(j.child, T @ j.origin)

    place(roots[0], np.eye(4))
    return src


def _read_semantics(folder: Path, links: dict) -> dict[str, str]:
    path = folder / "semantics.txt"
    out = {}
    if not path.is_file():
        return out
    for k, line in enumerate(path.read_text().splitlines(), 1):
        words = line.split()
        if not words:
            continue
        if len(words) != 3:
            raise PartNetError(f"{path}: line {k} must be 'LINK JOINT_KIND LABEL', got {line!r}")
        if words[0] not in links:
            raise PartNetError(f"{path}: line {k} names link {words[0]!r}, which mobility.urdf does not have")
        out[words[0]] = words[2]
    return out


def _read_mobility(folder: Path) -> list | None:
    path = folder / "mobility_v2.json"
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise PartNetError(f"{path}: not valid JSON: {e}") from e
    if not isinstance(doc, list):
        raise PartNetError(f"{path}: the top level must be a list of parts, got {type(doc).__name__}")
    for k, entry in enumerate(doc):
        if not isinstance(entry, dict) or not isinstance(entry.get("id"), int):
            raise PartNetError(f"{path}: entry {k} must be a mapping with an integer 'id'")
        if "parts" in entry and not isinstance(entry["parts"], list):
            raise PartNetError(f"{path}: entry {k} 'parts' must be a list, got {type(entry['parts']).__name__}")
        if not isinstance(entry.get("jointData", {}), dict):
            raise PartNetError(f"{path}: entry {k} 'jointData' must be a mapping")
        axis = entry.get("jointData", {}).get("axis")
        if axis is not None:
            d = axis.get("direction") if isinstance(axis, dict) else None
            if not (isinstance(d, list) and len(d) == 3 and all(isinstance(x, (int, float)) for x in d)):
                raise PartNetError(f"{path}: entry {k} 'jointData.axis.direction' must be 3 numbers, got {d!r}")
    return doc


# ------------------------------------------------------------------------------ the joint
def _chain(src: _Source, link: str) -> list[_Joint]:
    """Joints from ``link`` up to the root, nearest first."""
    by_child = {j.child: j for j in src.joints.values()}
    out = []
    while link in by_child:
        out.append(by_child[link])
        link = by_child[link].parent
    return out


def _subtree(src: _Source, link: str) -> set[str]:
    out = {link}
    for j in src.joints.values():
        if j.parent == link:
            out |= _subtree(src, j.child)
    return out


def _kind(joint_type: str) -> str:
    return {"continuous": "revolute", "revolute": "revolute", "prismatic": "prismatic"}.get(joint_type, joint_type)


def _matches(label: str, names: tuple[str, ...]) -> bool:
    label = label.lower()
    return any(label == n or label.endswith("_" + n) or label.startswith(n + "_") for n in names)


def choose_joint(src: _Source, family: str, joint: str | None, labels: dict[str, str]) -> _Joint:
    """The task's joint: ``--joint`` when given, else the one movable joint of the family's kind
    nearest above a link whose semantic label names the family's moving part (or a part
    ``--label`` maps onto the moving side)."""
    spec = FAMILY_IMPORT[family]
    movable = {n: j for n, j in src.joints.items() if j.type in ("revolute", "continuous", "prismatic")}
    if joint is not None:
        if joint not in src.joints:
            raise PartNetError(f"--joint {joint!r}: {src.urdf} has the joints {sorted(src.joints)}")
        if joint not in movable or _kind(movable[joint].type) != spec.joint_type:
            raise PartNetError(f"--joint {joint!r} is {src.joints[joint].type!r}; a {family}'s task needs a "
                               f"{spec.joint_type} joint (movable: "
                               f"{', '.join(f'{n} ({j.type})' for n, j in movable.items()) or 'none'})")
        return movable[joint]
    side = {label: s for label, s, _, _ in spec.surfaces}
    user_moving = [part for part, label in labels.items() if side.get(label) == "moving"]
    candidates = []
    for link, label in src.semantics.items():
        if not (_matches(label, spec.moving_names) or label in user_moving or link in user_moving):
            continue
        # Up through helper links (no geometry) to the first joint of the task's kind.
        for j in _chain(src, link):
            if j.name in movable and _kind(j.type) == spec.joint_type:
                candidates.append(j)
                break
            if src.links.get(j.parent):
                break  # a link with geometry: the part's own chain ends here
    names = sorted({j.name for j in candidates})
    if len(names) == 1:
        return src.joints[names[0]]
    listing = ", ".join(f"{n} ({j.type} -> {j.child}: {src.semantics.get(j.child, 'no label')})"
                        for n, j in movable.items()) or "none"
    if not names:
        raise PartNetError(f"{src.folder}: no {spec.joint_type} joint moves a part named like a {family}'s "
                           f"({', '.join(spec.moving_names)}) in semantics.txt; movable joints: {listing}. "
                           "Give --joint NAME")
    raise PartNetError(f"{src.folder}: several joints could be the {family}'s ({', '.join(names)}); give --joint NAME")


def _check_axis(src: _Source, j: _Joint) -> None:
    """A zero axis, or one that the part's mobility_v2.json entry contradicts, is refused."""
    if not np.linalg.norm(j.axis) > 1e-9:
        raise PartNetError(f"{src.urdf}: joint {j.name!r} <axis xyz> is zero")
    if src.mobility is None:
        return
    m = re.fullmatch(r"link_(\d+)", j.child) or re.fullmatch(r"link_(\d+)_helper", j.child)
    entry = next((e for e in src.mobility if m and e["id"] == int(m.group(1))), None)
    axis = None if entry is None else entry.get("jointData", {}).get("axis")
    if axis is None:
        return
    d = np.asarray(axis["direction"], float)
    if not np.linalg.norm(d) > 1e-9:
        raise PartNetError(f"{src.folder / 'mobility_v2.json'}: part {entry['id']} ({entry.get('name')}) "
                           "'jointData.axis.direction' is zero")
    # The URDF axis is in the joint's (child's) frame, the direction in the mesh frame.
    a_root, d_root = src.rest[j.child][:3, :3] @ j.axis, _mesh_frame(src) @ d
    cos = abs(float(a_root @ d_root)) / (np.linalg.norm(a_root) * np.linalg.norm(d_root))
    if cos < np.cos(np.deg2rad(5)):
        raise PartNetError(f"{src.folder / 'mobility_v2.json'}: part {entry['id']} ({entry.get('name')}) "
                           f"'jointData.axis.direction' {d.tolist()} is not mobility.urdf joint {j.name!r}'s "
                           f"<axis xyz> {j.axis.tolist()} ({np.degrees(np.arccos(min(cos, 1.0))):.1f} degrees apart)")


def _mesh_frame(src: _Source) -> np.ndarray:
    """Rotation of PartNet's mesh frame in the root frame: that of the links with geometry."""
    for link, geoms in src.links.items():
        if geoms:
            return src.rest[link][:3, :3]
    return np.eye(3)


# ------------------------------------------------------------------------------ meshes
def _load_obj(path: Path):
    import trimesh

    try:
        m = trimesh.load(path, force="mesh", process=False)
    except Exception as e:
        raise PartNetError(f"could not read mesh {path}: {e}") from e
    v = np.asarray(m.vertices, float)
    if len(v) == 0 or len(m.faces) == 0:
        raise PartNetError(f"mesh {path} is empty")
    if not np.isfinite(v).all():
        raise PartNetError(f"mesh {path} has non-finite vertices")
    return trimesh.Trimesh(v, np.asarray(m.faces), process=False)


def _obj_groups(path: Path) -> list[np.ndarray]:
    """The vertex sets of an OBJ's objects (``o`` / ``g`` lines): one V-HACD hull each."""
    verts, groups, current = [], [], []
    for line in path.read_text(errors="replace").splitlines():
        w = line.split()
        if not w:
            continue
        if w[0] == "v":
            verts.append([float(x) for x in w[1:4]])
        elif w[0] in ("o", "g") and current:
            groups.append(current)
            current = []
        elif w[0] == "f":
            current.extend(int(x.split("/")[0]) for x in w[1:])
    if current:
        groups.append(current)
    v = np.asarray(verts, float)
    if not len(v) or not np.isfinite(v).all():
        raise PartNetError(f"V-HACD mesh {path} has no (finite) vertices")
    out = []
    for idx in groups:
        idx = np.asarray(idx)
        idx = np.where(idx < 0, len(v) + idx, idx - 1)  # OBJ indices: 1-based, negative from the end
        if idx.min() < 0 or idx.max() >= len(v):
            raise PartNetError(f"V-HACD mesh {path}: a face names a vertex it does not have")
        out.append(v[np.unique(idx)])
    return out


def _apply(T: np.ndarray, v: np.ndarray) -> np.ndarray:
    return v @ T[:3, :3].T + T[:3, 3]


def _hull(points: np.ndarray):
    import trimesh

    try:
        h = trimesh.convex.convex_hull(points)
    except Exception:
        return None  # flat or degenerate: no volume to collide with
    return h if h.is_volume and h.volume > 0 else None


def _mesh_key(v: np.ndarray, f: np.ndarray) -> str:
    import coacd

    h = hashlib.sha256()
    h.update(np.ascontiguousarray(np.round(v, 9), dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(f, dtype=np.int64).tobytes())
    h.update(json.dumps({**COACD_SETTINGS, "coacd": getattr(coacd, "__version__", "?")}, sort_keys=True).encode())
    return h.hexdigest()[:24]


def coacd_pieces(vertices: np.ndarray, faces: np.ndarray) -> list[np.ndarray]:
    """Convex pieces (vertex arrays) of a mesh by CoACD, cached under the asset cache by the
    mesh's hash and the settings (a decomposition takes seconds to minutes)."""
    key = _mesh_key(vertices, faces)
    path = cache_root() / "coacd" / f"{key}.npz"
    if path.is_file():
        with np.load(path) as z:
            return [z[k] for k in sorted(z.files, key=lambda k: int(k[1:]))]
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(vertices, float), np.asarray(faces, np.int32)), **COACD_SETTINGS)
    out = [np.asarray(p[0], float) for p in parts]
    buf = io.BytesIO()
    np.savez(buf, **{f"p{k}": v for k, v in enumerate(out)})
    atomic_write_bytes(path, buf.getvalue())
    return out


def _inside(shell, points: np.ndarray, direction=(0.5773, 0.5774, 0.5775)) -> np.ndarray:
    """Points inside a closed shell by ray parity (an odd number of crossings along one ray)."""
    d = np.broadcast_to(np.asarray(direction, float), points.shape)
    _, ray = shell.ray.intersects_id(points, d, multiple_hits=True)[:2]
    return np.bincount(ray, minlength=len(points)) % 2 == 1


def clean_visual(elements: list) -> tuple[list, list, dict]:
    """PartNet visual meshes (one shell per part file) -> the same meshes cleaned.

    Drops duplicate faces (PartNet meshes often hold every face twice, once per winding) and
    internal faces (solid on both sides: partitions, or surface buried in another part), and turns
    the kept faces outward; inside is read by ray parity against each part's own shell.
    -> (cleaned meshes, the shells before internal faces were dropped (closed where the input
    was: what a decomposition wants), counts of faces removed or flipped)."""
    import trimesh

    counts = {"duplicate_faces": 0, "internal_faces": 0, "flipped_faces": 0}
    shells = []
    for e in elements:
        m = trimesh.Trimesh(np.asarray(e.vertices), np.asarray(e.faces), process=True)
        m.update_faces(m.nondegenerate_faces())
        faces = np.asarray(m.faces)
        _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
        counts["duplicate_faces"] += len(faces) - len(first)
        shells.append(trimesh.Trimesh(np.asarray(m.vertices), faces[np.sort(first)], process=False))
    out, oriented = [], []
    for k, m in enumerate(shells):
        c, n = np.asarray(m.triangles_center), np.asarray(m.face_normals)
        eps = 1e-4 * max(float(np.ptp(np.asarray(m.vertices), axis=0).max()), 1e-9)
        if m.is_watertight:  # one closed shell: its winding fixed by the face graph (no rays)
            fixed = m.copy()
            trimesh.repair.fix_normals(fixed)
            front = np.einsum("ij,ij->i", np.asarray(fixed.face_normals), n) < 0
            back = np.zeros(len(c), bool)
        else:
            front, back = _inside(m, c + eps * n), _inside(m, c - eps * n)
        internal = front & back
        for o, other in enumerate(shells):  # buried in another part: inside it on both sides
            if o != k and _overlap(m, other):
                internal |= _inside(other, c + eps * n) & _inside(other, c - eps * n)
        flip = front & ~back  # the solid is in front of the face: it faces inward
        faces = np.asarray(m.faces).copy()
        faces[flip] = faces[flip][:, ::-1]
        counts["internal_faces"] += int(internal.sum())
        counts["flipped_faces"] += int((flip & ~internal).sum())
        oriented.append(trimesh.Trimesh(np.asarray(m.vertices), faces, process=False))
        kept = trimesh.Trimesh(np.asarray(m.vertices), faces[~internal], process=False)
        kept.remove_unreferenced_vertices()
        out.append(kept)
    return out, oriented, counts


def _overlap(a, b) -> bool:
    alo, ahi = np.asarray(a.vertices).min(0), np.asarray(a.vertices).max(0)
    blo, bhi = np.asarray(b.vertices).min(0), np.asarray(b.vertices).max(0)
    return bool((alo <= bhi).all() and (blo <= ahi).all())


# ------------------------------------------------------------------------------ the import
@dataclass(frozen=True)
class PartNetReport:
    folder: Path
    object_id: str
    family: str
    joint: str
    collision: str
    pieces: dict[str, int]
    scale: float
    visual_gap_mm: dict[str, float]
    cleaned: dict[str, int]
    replaced: Path | None = None

    @property
    def visual_matches(self) -> bool:
        return self.visual_gap_mm["p95"] <= 1000 * VISUAL_GAP_TOLERANCE_M


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a to unit vector b."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1 + 1e-9:  # opposite: a half turn about any axis orthogonal to a
        axis = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def _yaw_to(direction: np.ndarray, target: np.ndarray) -> np.ndarray:
    """A rotation about z turning the horizontal part of ``direction`` onto ``target``."""
    d = np.array([direction[0], direction[1], 0.0])
    if np.linalg.norm(d) < 1e-9:
        return np.eye(3)
    return _rotation_between(d, np.asarray(target, float))


def _parse_labels(labels: list[str] | None, family: str) -> dict[str, str]:
    spec = FAMILY_IMPORT[family]
    names = [s[0] for s in spec.surfaces]
    out = {}
    for text in labels or []:
        part, sep, label = text.partition("=")
        if not sep or not part or not label:
            raise PartNetError(f"--label {text!r}: expected PART=LABEL (PART: a semantics.txt label or link name)")
        if label not in names:
            raise PartNetError(f"--label {text!r}: a {family} has the surface labels {names}")
        out[part] = label
    return out


def _source_hash(src: _Source, options: dict) -> str:
    h = hashlib.sha256(json.dumps({**options, "importer": IMPORTER_VERSION}, sort_keys=True).encode())
    files = sorted({src.urdf, *(p for p in (src.folder / "semantics.txt", src.folder / "mobility_v2.json") if p.is_file()),
                    *(g.mesh for gs in src.links.values() for g in gs),
                    *(g.mesh.with_name(g.mesh.stem + "_vhacd.obj") for gs in src.links.values() for g in gs
                      if g.mesh.with_name(g.mesh.stem + "_vhacd.obj").is_file())})
    for p in files:
        h.update(str(p.relative_to(src.folder) if p.is_relative_to(src.folder) else p).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def default_id(folder: Path, family: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(folder).resolve().name).strip("._") or "object"
    return f"pm_{family}_{name}"


def import_partnet(folder: str | Path, family: str, *, size_mm: float | None = None, joint: str | None = None,
                   labels: list[str] | None = None, out: Path | None = None, collision: str = "coacd",
                   mass_kg: float | None = None, object_id: str | None = None) -> PartNetReport:
    """Convert a PartNet-Mobility folder into a validated object folder and register its id.

    Without ``out`` the folder goes into the asset cache, keyed by a hash of the inputs and
    options (a second identical import returns the first's folder)."""
    if family not in FAMILY_IMPORT:
        raise PartNetError(f"--family {family!r}: families are {sorted(FAMILY_IMPORT)}")
    if collision not in COLLISIONS:
        raise PartNetError(f"--collision {collision!r}: one of {COLLISIONS}")
    spec = FAMILY_IMPORT[family]
    size_mm = spec.size_mm if size_mm is None else float(size_mm)
    if not np.isfinite(size_mm) or not 5 <= size_mm <= 1000:
        raise PartNetError(f"--size-mm {size_mm:g}: the object's largest extent, in millimetres (5-1000)")
    mass_kg = spec.mass_kg if mass_kg is None else float(mass_kg)
    if not (np.isfinite(mass_kg) and mass_kg > 0):
        raise PartNetError(f"--mass-kg {mass_kg:g}: the mass must be a positive number of kilograms")
    src_folder = Path(folder)
    if not src_folder.is_dir():
        raise PartNetError(f"not a folder: {src_folder}")
    obj_id = check_object_id(object_id or default_id(src_folder, family), "--id")
    if generated_id(obj_id):
        raise PartNetError(f"--id {obj_id!r} has the form of a generated object's id (FAMILY_SEED); choose another")
    label_map = _parse_labels(labels, family)
    src = read_partnet(src_folder)
    for part in label_map:
        if part not in src.semantics.values() and part not in src.links:
            raise PartNetError(f"--label {part}=...: {src.folder / 'semantics.txt'} has no part {part!r} "
                               f"(parts: {sorted(set(src.semantics.values()))}; links: {sorted(src.links)})")
    j = choose_joint(src, family, joint, label_map)
    _check_axis(src, j)
    options = {"family": family, "size_mm": size_mm, "joint": j.name, "labels": label_map, "collision": collision,
               "mass_kg": mass_kg, "id": obj_id}
    dest = Path(out) if out is not None else \
        cache_root() / "objects" / "imported" / f"{obj_id}-{_source_hash(src, options)}"
    if out is None and (dest / "parts.json").is_file():
        validate_object_folder(dest)
        prev = register_object(obj_id, dest)
        return _report_of(dest, prev)
    if out is not None and dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise PartNetError(f"--out {dest} exists and is not empty: give a new folder (nothing was written)")
    bp, extra = _convert(src, family, j, size_mm, mass_kg, collision, label_map, obj_id)
    visuals = extra.pop("visuals")
    with atomic_directory(dest) as tmp:
        try:
            write_object(bp, tmp)
        except ValueError as e:  # a label's faces: none facing its way, or all covered
            raise PartNetError(f"{src.folder}: {e}; map the part with --label PART=LABEL") from e
        for link, mesh in visuals.items():
            if len(mesh.faces):  # else the pieces written as the visual stay
                atomic_write_text(tmp / "meshes" / f"{link}.obj", obj_text(mesh.vertices, mesh.faces))
        doc = json.loads((tmp / "parts.json").read_text())
        doc.pop("generator_version", None)  # marks generated objects (whose visuals are their pieces)
        doc["seed"] = None
        doc["source"] = extra
        atomic_write_text(tmp / "parts.json", json.dumps(doc, indent=1, sort_keys=True) + "\n")
        validate_object_folder(tmp)
    prev = register_object(obj_id, dest)
    return _report_of(dest, prev)


def _report_of(dest: Path, replaced: Path | None) -> PartNetReport:
    doc = json.loads((dest / "parts.json").read_text())
    s = doc["source"]
    return PartNetReport(dest, doc["id"], doc["family"], s["joint"], s["collision"], s["pieces"], s["scale"],
                         s["visual_gap_mm"], s["cleaned"], replaced)


class _Imported(Blueprint):
    """A Blueprint whose id is given, not FAMILY_SEED (written by the generated objects' writer)."""

    name: str = ""

    @property
    def object_id(self) -> str:
        return self.name


def _convert(src: _Source, family: str, j: _Joint, size_mm: float, mass_kg: float, collision: str,
             label_map: dict[str, str], obj_id: str):
    import trimesh

    spec = FAMILY_IMPORT[family]
    moving = _subtree(src, j.child)
    # Per source link with geometry: its visual mesh and its convex pieces, in the root frame at rest.
    # Per source link with geometry: its cleaned visual meshes (one per part file) and its convex
    # pieces, in the root frame at rest (unit-normalised: another --size-mm reuses the CoACD cache).
    visual, pieces, elements = {}, {}, {}
    cleaned = {"duplicate_faces": 0, "internal_faces": 0, "flipped_faces": 0}
    for link, geoms in src.links.items():
        if not geoms:
            continue
        T = src.rest[link]
        parts, pieces[link] = [], []
        for g in geoms:
            m = _load_obj(g.mesh)
            Tg = T @ g.origin @ np.diag([*g.scale, 1.0])
            parts.append(trimesh.Trimesh(_apply(Tg, np.asarray(m.vertices)), np.asarray(m.faces), process=False))
            if collision == "vhacd":
                vh = g.mesh.with_name(g.mesh.stem + "_vhacd.obj")
                if not vh.is_file():
                    raise PartNetError(f"--collision vhacd: {vh} is missing (the V-HACD hulls of {g.mesh.name}); "
                                       "use --collision coacd")
                pieces[link].extend(_apply(Tg, v) for v in _obj_groups(vh))
        elements[link], shells, counts = clean_visual(parts)
        for k in cleaned:
            cleaned[k] += counts[k]
        if collision == "coacd":  # one decomposition per part file: simpler (closed) shapes, faster
            for e in shells:
                if len(e.faces):
                    pieces[link].extend(coacd_pieces(np.asarray(e.vertices), np.asarray(e.faces)))
        visual[link] = trimesh.util.concatenate(elements[link])
    if not any(l in moving for l in visual) or not any(l not in moving for l in visual):
        raise PartNetError(f"{src.urdf}: joint {j.name!r} must have geometry on both sides (moving: {sorted(moving)})")

    # The joint at rest in the root frame; the positive direction is the task's motion.
    Tj = src.rest[j.child]
    origin, axis = Tj[:3, 3].copy(), Tj[:3, :3] @ (j.axis / np.linalg.norm(j.axis))
    cm = np.mean(np.concatenate([visual[l].vertices for l in visual if l in moving]), axis=0)
    cb = np.mean(np.concatenate([visual[l].vertices for l in visual if l not in moving]), axis=0)
    up_root = _mesh_frame(src) @ np.array([0.0, 1.0, 0.0])  # PartNet's meshes are y-up
    kind = _kind(j.type)
    if family in ("bottle", "spray_press"):
        up = axis if axis @ (cm - cb) > 0 else -axis  # the cap or head is on top
        R = _rotation_between(up, np.array([0.0, 0, 1]))
    elif family == "spray_trigger":
        R = _rotation_between(up_root, np.array([0.0, 0, 1]))
        R = _yaw_to(R @ (cm - cb), [1.0, 0, 0]) @ R  # the trigger hangs at the front (+x)
    elif family == "pen":
        R = _rotation_between(cm - cb, np.array([1.0, 0, 0]))  # lying, button at +x
    else:  # stapler: upright, the arm reaching forward (+x) from the hinge, then on its side
        R = _rotation_between(up_root, np.array([0.0, 0, 1]))
        R = ON_SIDE @ _yaw_to(R @ (cm - origin), [1.0, 0, 0]) @ R
    # The sign of q: unscrewing (counter-clockwise seen from above) for a cap, towards the
    # body for a button, a trigger or a stapler arm.
    if family == "bottle":
        sign = 1.0 if (R @ axis)[2] > 0 else -1.0
    elif kind == "prismatic":
        sign = 1.0 if axis @ (cb - cm) > 0 else -1.0
    else:
        target = cb - cm
        if family == "spray_trigger":  # towards the body's vertical axis, not its centroid's height
            target = target - (target @ up_root) * up_root
        sign = 1.0 if np.cross(axis, cm - origin) @ target > 0 else -1.0

    # The scale: the real size over the largest extent as modelled (turned to the rest pose).
    allv = np.concatenate([visual[l].vertices for l in visual] + [v for l in pieces for v in pieces[l]]) @ R.T
    s = size_mm * 1e-3 / float(np.ptp(allv, axis=0).max())
    # Where the rest lies in the URDF's q, and how far the task's motion goes from it: up to the
    # closing limit from the modelled pose, at most the family's travel (a stapler modelled shut
    # rests opened by that much).
    lo, hi = j.lower, j.upper
    if j.type == "continuous" or lo is None or hi is None:
        if family != "bottle":
            raise PartNetError(f"{src.urdf}: joint {j.name!r} has no <limit lower upper>; a {family}'s joint needs one")
        q_rest, travel = 0.0, None
    elif not hi > lo:
        raise PartNetError(f"{src.urdf}: joint {j.name!r} <limit> needs upper > lower, got {lo:g}, {hi:g}")
    elif family == "bottle":
        q_rest, travel = float(np.clip(0.0, lo, hi)), None
    else:
        q_close = hi if sign > 0 else lo
        room = abs(q_close - float(np.clip(0.0, lo, hi)))
        travel = room if room > 1e-6 else hi - lo
        if spec.max_travel is not None:  # in metres for a slider: the URDF's units are the mesh's
            travel = min(travel, spec.max_travel / (s if kind == "prismatic" else 1.0))
        q_rest = q_close - sign * travel
    # The moving side at the rest value (the meshes are modelled at q = 0).
    M = np.eye(4)
    if q_rest != 0.0:
        if kind == "revolute":
            M[:3, :3] = _axis_rotation(axis, q_rest)
            M[:3, 3] = origin - M[:3, :3] @ origin
        else:
            M[:3, 3] = axis * q_rest
    R4 = np.eye(4)
    R4[:3, :3] = R
    for l in visual:
        T = R4 @ (M if l in moving else np.eye(4))
        visual[l] = visual[l].copy().apply_transform(T)
        elements[l] = [e.copy().apply_transform(T) for e in elements[l]]
        pieces[l] = [_apply(T, v) for v in pieces[l]]
    origin, axis = R @ (origin + M[:3, 3] if kind == "prismatic" else origin), R @ axis * sign

    # Rest on z = 0, centred over the origin, in metres.
    allv = np.concatenate([visual[l].vertices for l in visual] + [v for l in pieces for v in pieces[l]])
    lo3, hi3 = allv.min(0), allv.max(0)
    shift = -np.array([(lo3[0] + hi3[0]) / 2, (lo3[1] + hi3[1]) / 2, lo3[2]]) * s
    for l in visual:
        for m in (visual[l], *elements[l]):
            m.apply_scale(s)
            m.apply_translation(shift)
        pieces[l] = [v * s + shift for v in pieces[l]]
    origin = origin * s + shift
    if family == "bottle":
        upper, q_one = 3 * 2 * np.pi, np.pi  # as generated caps: three turns, half a turn = theta 1
    else:
        upper = q_one = float(travel * (s if kind == "prismatic" else 1.0))
        if not upper > (1e-4 if kind == "prismatic" else np.deg2rad(0.5)):
            raise PartNetError(f"{src.urdf}: joint {j.name!r} leaves no room for the {family}'s motion "
                               f"(limits {lo:g}..{hi:g})")
    child = "moving"
    hulls: dict[str, list] = {BASE: [], child: []}
    for l in visual:
        side = child if l in moving else BASE
        part = src.semantics.get(l, l)
        for v in pieces[l]:
            h = _hull(v)
            if h is None or h.volume < MIN_PIECE_VOLUME:
                continue
            if side == child:
                h.apply_translation(-origin)
            hulls[side].append(Piece(part, h))
    for side, ps in hulls.items():
        if not ps:
            raise PartNetError(f"{src.folder}: the {'moving part' if side == child else 'base'} has no convex "
                               f"piece with volume after the {collision} decomposition")

    # Labels: each of the family's surfaces on the parts of its side (or those --label maps).
    surfaces, points = [], []
    for name, side, direction, min_cos in spec.surfaces:
        link = child if side == "moving" else BASE
        mapped = [p for p, lab in label_map.items() if lab == name]
        parts_here = {src.semantics.get(l, l) for l in visual if (l in moving) == (link == child)}
        for p in mapped:
            chosen = src.semantics.get(p, p)
            if chosen not in parts_here:
                raise PartNetError(f"--label {p}={name}: {name} belongs on the {side} side "
                                   f"({'the part the joint moves' if side == 'moving' else 'the body'}), "
                                   f"whose parts are {sorted(parts_here)}")
        want = {src.semantics.get(p, p) for p in mapped} or parts_here
        # One part name per label: pieces of the wanted parts are renamed to the label's own.
        hulls[link] = [Piece(name if p.part in want else p.part, p.mesh) for p in hulls[link]]
        surfaces.append(SurfaceLabel(name, link, name, None if direction is None else tuple(map(float, direction)),
                                     min_cos))
    if "cap_centre" in spec.points:
        # On the cap's axis, halfway up the cap (in the moving link's frame: origin on the axis).
        ax = axis / np.linalg.norm(axis)
        v = np.concatenate([p.mesh.vertices for p in hulls[child]])
        h = v @ ax
        points.append(PointLabel("cap_centre", child, tuple(float(x) for x in ax * (h.min() + h.max()) / 2)))
    jd = JointDef(kind, child, tuple(float(x) for x in origin), tuple(float(x) for x in axis / np.linalg.norm(axis)),
                  upper=float(upper), q_one=float(q_one), damping=spec.damping, stiffness=spec.stiffness)
    bp = _Imported(family, None, {"size_mm": size_mm}, hulls, jd, surfaces, points, mass_kg)  # type: ignore[arg-type]
    bp.name = obj_id
    # Visual meshes per object link; how far they sit from the collision surface.
    vis = {}
    for side in (BASE, child):
        m = trimesh.util.concatenate([e for l in visual if (l in moving) == (side == child) for e in elements[l]])
        if side == child:
            m.apply_translation(-origin)
        vis[side] = m
    gap = _visual_gap(vis, hulls, origin, child)
    extra = {"format": "partnet-mobility", "folder": str(src.folder.resolve()), "joint": j.name,
             "collision": collision, "scale": float(s), "pieces": {k: len(v) for k, v in hulls.items()},
             "visual_gap_mm": gap, "cleaned": cleaned, "importer_version": IMPORTER_VERSION,
             "frame": "z up, resting on z = 0; clouds, SDF and penetration use the collision pieces",
             "visuals": vis}
    return bp, extra


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _visual_gap(vis: dict, hulls: dict, origin: np.ndarray, child: str, n: int = 2000) -> dict[str, float]:
    """Distances (mm) from samples of the visual surface to the collision surface at rest."""
    import trimesh

    off = {BASE: np.zeros(3), child: origin}
    col = trimesh.util.concatenate([p.mesh.copy().apply_translation(off[s]) for s, ps in hulls.items() for p in ps])
    pts = np.concatenate([np.asarray(trimesh.sample.sample_surface(m.copy().apply_translation(off[s]), n, seed=0)[0])
                          for s, m in vis.items() if len(m.faces)])
    _, d, _ = trimesh.proximity.closest_point(col, pts)
    return {"p95": round(1000 * float(np.quantile(d, 0.95)), 3), "max": round(1000 * float(d.max()), 3)}
