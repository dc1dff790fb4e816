"""Convert a MuJoCo hand (MJCF) into one URDF, from MuJoCo's *compiled* model.

Reading the compiled ``MjModel`` rather than the XML means defaults, classes, ``euler``/
``axisangle`` and mesh scales are already resolved by MuJoCo itself. Two facts of the compiled
model matter here:

* MuJoCo re-centres every mesh at its own inertial frame and folds the inverse offset into
  ``geom_pos``/``geom_quat``; we export the compiled vertices with the compiled geom pose, which
  is consistent by construction.
* A MuJoCo joint may sit at an anchor inside its body; a URDF joint sits at the child link's
  origin. Each link frame is therefore placed at its joint anchor and its geoms are shifted back.

The subtree below ``root_body`` becomes the robot. Its parent joints (the wrist joints of the
Shadow hand) connect a massless mount link named ``root_link`` placed at ``root_body``'s frame,
so the URDF root is the floating wrist and the forearm geometry above it is left out.
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dextog_dist.errors import AssetError
from dextog_dist.io import atomic_directory, atomic_write_bytes, atomic_write_text, cache_root

# Bump when the output of this converter changes, so cached URDFs are rebuilt.
CONVERTER_VERSION = "2"

_GEOM_SPHERE, _GEOM_CAPSULE, _GEOM_CYLINDER, _GEOM_BOX, _GEOM_MESH = 2, 3, 5, 6, 7
_JOINT_SLIDE, _JOINT_HINGE = 2, 3


class HandAssetError(AssetError):
    """A hand asset (MJCF, URDF or mesh) is missing or malformed."""


@dataclass(frozen=True)
class MjcfConversion:
    """What to take from an MJCF file and how to name it in the URDF."""

    mjcf_path: Path
    root_body: str  # MJCF body whose subtree is the robot (prefixed name)
    root_link: str  # name of the mount link the URDF is rooted at
    strip_prefix: str = ""  # removed from body/joint names ("robot0:")
    visual_groups: tuple[int, ...] = (1,)
    collision_groups: tuple[int, ...] = (4,)
    robot_name: str = "hand"


@dataclass(frozen=True)
class ConvertedHand:
    urdf: Path  # full URDF (visuals + collisions)
    urdf_novisual: Path  # collisions only, for SAPIEN without a render device
    folder: Path


def _source_files(mjcf_path: Path) -> list[Path]:
    """Files whose bytes determine the conversion: the MJCF folder and the mesh folders."""
    files = sorted(p for p in mjcf_path.parent.glob("*.xml"))
    # Mesh files are resolved relative to the compiler's meshdir; hash the folder they live in.
    mesh_dirs = set()
    for xml in files:
        text = xml.read_text(errors="replace")
        if "meshdir" in text:
            root = ET.fromstring(text)
            for comp in root.iter("compiler"):
                if comp.get("meshdir"):
                    mesh_dirs.add((xml.parent / comp.get("meshdir")).resolve())
    for d in sorted(mesh_dirs):
        files += sorted(d.glob("*"))
    return files


def source_hash(conv: MjcfConversion) -> str:
    h = hashlib.sha256()
    h.update(CONVERTER_VERSION.encode())
    h.update(repr((conv.root_body, conv.root_link, conv.strip_prefix, conv.visual_groups,
                   conv.collision_groups, conv.robot_name)).encode())
    for f in _source_files(conv.mjcf_path):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _quat_to_rpy(q: np.ndarray) -> tuple[float, float, float]:
    """MuJoCo quaternion (w, x, y, z) to URDF roll-pitch-yaw (fixed XYZ axes)."""
    w, x, y, z = (float(v) for v in q / np.linalg.norm(q))
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return roll, pitch, yaw


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    u = np.array([x, y, z])
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.atleast_1d(v))


def _origin(parent: ET.Element, xyz: np.ndarray, quat: np.ndarray) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(_quat_to_rpy(quat)))


def convert(conv: MjcfConversion, out_dir: Path) -> ConvertedHand:
    """Write ``hand.urdf``, ``hand_novisual.urdf`` and ``meshes/*.stl`` into ``out_dir``."""
    import mujoco
    import trimesh

    if not conv.mjcf_path.is_file():
        raise HandAssetError(f"MJCF file not found: {conv.mjcf_path}")
    try:
        m = mujoco.MjModel.from_xml_path(str(conv.mjcf_path))
    except Exception as e:  # mujoco raises ValueError with the parser message
        raise HandAssetError(f"MuJoCo could not compile {conv.mjcf_path}: {e}") from e

    def name(kind, i) -> str:
        n = getattr(m, kind)(i).name
        return n[len(conv.strip_prefix):] if conv.strip_prefix and n.startswith(conv.strip_prefix) else n

    body_names = [m.body(i).name for i in range(m.nbody)]
    if conv.root_body not in body_names:
        raise HandAssetError(f"root body {conv.root_body!r} not in {conv.mjcf_path.name}")
    root = body_names.index(conv.root_body)

    # The subtree, in MuJoCo's (depth-first) body order so parents come first.
    subtree = [root]
    for b in range(root + 1, m.nbody):
        if m.body_parentid[b] in subtree:
            subtree.append(b)

    # Per body: its joint chain (parent to child) and the anchor of its last joint.
    anchor = {}
    for b in subtree:
        nj = int(m.body_jntnum[b])
        adr = int(m.body_jntadr[b])
        anchor[b] = m.jnt_pos[adr + nj - 1].copy() if nj else np.zeros(3)

    robot = ET.Element("robot", name=conv.robot_name)
    robot_nv = ET.Element("robot", name=conv.robot_name)
    mesh_dir = out_dir / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    written_meshes: dict[int, str] = {}

    def add_link(lname: str, b: int | None) -> tuple[ET.Element, ET.Element]:
        full = ET.SubElement(robot, "link", name=lname)
        novis = ET.SubElement(robot_nv, "link", name=lname)
        inert_src = (1e-3, np.zeros(3), np.array([1.0, 0, 0, 0]), np.full(3, 1e-7)) if b is None else (
            float(m.body_mass[b]), m.body_ipos[b] - anchor[b], m.body_iquat[b], m.body_inertia[b])
        for el in (full, novis):
            inertial = ET.SubElement(el, "inertial")
            _origin(inertial, inert_src[1], inert_src[2])
            ET.SubElement(inertial, "mass", value=f"{max(inert_src[0], 1e-6):.9g}")
            ix, iy, iz = (max(float(v), 1e-9) for v in inert_src[3])
            ET.SubElement(inertial, "inertia", ixx=f"{ix:.9g}", iyy=f"{iy:.9g}", izz=f"{iz:.9g}",
                          ixy="0", ixz="0", iyz="0")
        return full, novis

    def geometry(el: ET.Element, g: int) -> bool:
        gtype = int(m.geom_type[g])
        size = m.geom_size[g]
        geo = ET.SubElement(el, "geometry")
        if gtype == _GEOM_SPHERE:
            ET.SubElement(geo, "sphere", radius=f"{size[0]:.9g}")
        elif gtype == _GEOM_CAPSULE:  # MuJoCo: (radius, half-length) along local z
            ET.SubElement(geo, "capsule", radius=f"{size[0]:.9g}", length=f"{2 * size[1]:.9g}")
        elif gtype == _GEOM_CYLINDER:
            ET.SubElement(geo, "cylinder", radius=f"{size[0]:.9g}", length=f"{2 * size[1]:.9g}")
        elif gtype == _GEOM_BOX:  # MuJoCo sizes are half-extents
            ET.SubElement(geo, "box", size=_fmt(2 * size[:3]))
        elif gtype == _GEOM_MESH:
            mid = int(m.geom_dataid[g])
            if mid not in written_meshes:
                va, vn = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
                fa, fn = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
                verts = np.asarray(m.mesh_vert[va:va + vn], dtype=np.float64)
                faces = np.asarray(m.mesh_face[fa:fa + fn], dtype=np.int64)
                if not np.isfinite(verts).all():
                    raise HandAssetError(f"mesh {m.mesh(mid).name!r} has non-finite vertices")
                mesh = trimesh.Trimesh(verts, faces, process=False)
                fname = f"{name('mesh', mid).replace(':', '_')}.stl"
                atomic_write_bytes(mesh_dir / fname, mesh.export(file_type="stl"))
                written_meshes[mid] = fname
            ET.SubElement(geo, "mesh", filename=f"meshes/{written_meshes[mid]}")
        else:
            el.remove(geo)
            return False
        return True

    def add_geoms(full: ET.Element, novis: ET.Element, b: int) -> None:
        for g in range(m.ngeom):
            if int(m.geom_bodyid[g]) != b:
                continue
            group = int(m.geom_group[g])
            pos = m.geom_pos[g] - anchor[b]
            quat = m.geom_quat[g]
            targets = []
            if group in conv.visual_groups:
                targets.append((full, "visual"))
            if group in conv.collision_groups:
                targets += [(full, "collision"), (novis, "collision")]
            for parent, tag in targets:
                el = ET.SubElement(parent, tag)
                _origin(el, pos, quat)
                if not geometry(el, g):
                    parent.remove(el)

    add_link(conv.root_link, None)
    for b in subtree:
        full, novis = add_link(name("body", b), b)
        add_geoms(full, novis, b)

    def add_joint(jname: str, jtype: str, parent: str, child: str, xyz, quat, j: int | None):
        for r in (robot, robot_nv):
            el = ET.SubElement(r, "joint", name=jname, type=jtype)
            ET.SubElement(el, "parent", link=parent)
            ET.SubElement(el, "child", link=child)
            _origin(el, xyz, quat)
            if j is not None:
                ET.SubElement(el, "axis", xyz=_fmt(m.jnt_axis[j]))
                lo, hi = m.jnt_range[j]
                ET.SubElement(el, "limit", lower=f"{lo:.9g}", upper=f"{hi:.9g}", effort="10", velocity="5")
                ET.SubElement(el, "dynamics", damping=f"{float(m.dof_damping[m.jnt_dofadr[j]]):.6g}")

    for b in subtree:
        parent_b = int(m.body_parentid[b])
        parent_link = conv.root_link if b == root else name("body", parent_b)
        parent_anchor = np.zeros(3) if b == root else anchor[parent_b]
        # Body frame in the parent link frame (root: the mount sits at the body's own frame).
        if b == root:
            pos, quat = np.zeros(3), np.array([1.0, 0, 0, 0])
        else:
            pos, quat = m.body_pos[b] - parent_anchor, m.body_quat[b]
        nj = int(m.body_jntnum[b])
        adr = int(m.body_jntadr[b])
        if nj == 0:
            add_joint(f"{name('body', b)}_fixed", "fixed", parent_link, name("body", b), pos, quat, None)
            continue
        # Several joints on one body become a chain of massless links (not needed by the Shadow
        # hand, but MuJoCo allows it and a silent merge would be wrong).
        prev, prev_pos, prev_quat = parent_link, pos, quat
        for k in range(nj):
            j = adr + k
            jt = int(m.jnt_type[j])
            if jt not in (_JOINT_HINGE, _JOINT_SLIDE):
                raise HandAssetError(f"joint {m.joint(j).name!r}: only hinge and slide joints convert")
            last = k == nj - 1
            child = name("body", b) if last else f"{name('joint', j)}_link"
            if not last:
                add_link(child, None)
            offset = _quat_rotate(prev_quat, m.jnt_pos[j]) if k == 0 else m.jnt_pos[j] - m.jnt_pos[j - 1]
            add_joint(name("joint", j), "revolute" if jt == _JOINT_HINGE else "prismatic",
                      prev, child, prev_pos + offset, prev_quat, j)
            prev, prev_pos, prev_quat = child, np.zeros(3), np.array([1.0, 0, 0, 0])

    for r, fname in ((robot, "hand.urdf"), (robot_nv, "hand_novisual.urdf")):
        ET.indent(r)
        atomic_write_text(out_dir / fname, '<?xml version="1.0"?>\n' + ET.tostring(r, encoding="unicode") + "\n")
    return ConvertedHand(out_dir / "hand.urdf", out_dir / "hand_novisual.urdf", out_dir)


def converted_hand(conv: MjcfConversion) -> ConvertedHand:
    """The converted hand, built once per source hash into the cache."""
    folder = cache_root() / "hands" / f"{conv.robot_name}-{source_hash(conv)}"
    if not (folder / "hand_novisual.urdf").is_file():
        with atomic_directory(folder) as tmp:
            convert(conv, tmp)
    return ConvertedHand(folder / "hand.urdf", folder / "hand_novisual.urdf", folder)
