"""The floating hand: the hand URDF mounted on six root joints (x, y, z prismatic, then
revolute about the moving x, y, z axes), so a physics engine can place and drive the wrist
like ManiSkill's floating-hand agents do, without an arm.

The root joints come first and are named ``root_x .. root_rz``; the hand's fixed joints (the
Shadow wrist) become URDF ``fixed`` joints so the simulator has exactly 6 + 22 degrees of
freedom. ``root_qpos`` turns a grasp pose (rotation R, translation t of the hand root in the
world) into the six root joint values: with intrinsic X-Y-Z Euler angles (a, b, c),
R = Rx(a) Ry(b) Rz(c), which is what the chain x -> y -> z composes.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from dextog_dist.hand.mjcf_to_urdf import HandAssetError
from dextog_dist.io import atomic_write_text

ROOT_JOINTS = ("root_x", "root_y", "root_z", "root_rx", "root_ry", "root_rz")
_AXES = ((1, 0, 0), (0, 1, 0), (0, 0, 1)) * 2
_VERSION = "1"


def floating_urdf(hand, visual: bool = False) -> Path:
    """The floating variant of ``hand``'s URDF, written once beside the source URDF."""
    src = hand.asset.path(visual)
    key = hashlib.sha256(_VERSION.encode() + src.read_bytes()).hexdigest()[:12]
    out = src.with_name(f"{src.stem}_floating_{key}.urdf")
    if out.is_file():
        return out
    try:
        root = ET.parse(src).getroot()
    except ET.ParseError as e:
        raise HandAssetError(f"malformed URDF {src}: {e}") from e
    for j in root.findall("joint"):
        if j.get("name") in hand.spec.fixed_joints:
            # A fixed joint at its held value is a revolute joint frozen at 0 only when the
            # held value is 0; anything else would need the rotation folded into the origin.
            if abs(hand.spec.fixed_joints[j.get("name")]) > 1e-9:
                raise HandAssetError(f"fixed joint {j.get('name')} is held at a non-zero value")
            j.set("type", "fixed")
            for tag in ("axis", "limit"):
                for e in j.findall(tag):
                    j.remove(e)
    names = ["root_mount"] + [f"{n}_link" for n in ROOT_JOINTS[:-1]]
    children = names[1:] + [hand.spec.root_link]
    for n in names:  # tiny inertias: the chain's mass sits in the hand links
        link = ET.Element("link", name=n)
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(inertial, "mass", value="0.01")
        ET.SubElement(inertial, "inertia", ixx="1e-6", iyy="1e-6", izz="1e-6", ixy="0", ixz="0", iyz="0")
        root.insert(0, link)
    for k, (jn, parent, child) in enumerate(zip(ROOT_JOINTS, names, children)):
        j = ET.SubElement(root, "joint", name=jn, type="prismatic" if k < 3 else "revolute")
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=child)
        ET.SubElement(j, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(j, "axis", xyz=" ".join(map(str, _AXES[k])))
        lim = (-2.0, 2.0) if k < 3 else (-2 * np.pi, 2 * np.pi)
        ET.SubElement(j, "limit", lower=str(lim[0]), upper=str(lim[1]), effort="1000", velocity="10")
    atomic_write_text(out, ET.tostring(root, encoding="unicode"))
    return out


def root_qpos(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """B,3,3 rotations and B,3 translations -> B,6 root joint values (x, y, z, a, b, c)."""
    from scipy.spatial.transform import Rotation

    R, t = np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64)
    abc = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler("XYZ")
    return np.concatenate([t.reshape(-1, 3), abc], axis=1)


def root_pose(q6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of ``root_qpos``: B,6 -> (B,3,3, B,3)."""
    from scipy.spatial.transform import Rotation

    q6 = np.asarray(q6, dtype=np.float64).reshape(-1, 6)
    return Rotation.from_euler("XYZ", q6[:, 3:]).as_matrix(), q6[:, :3]
