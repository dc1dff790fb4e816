"""Resolve a HandSpec's asset to the one URDF pair every consumer loads.

SAPIEN, ManiSkill and pytorch-kinematics all read the same cached files:
``hand.urdf`` (visuals + collisions) and ``hand_novisual.urdf`` (collisions only: SAPIEN refuses
visuals without a render device). Both are keyed by a hash of the source bytes, so editing the
source asset rebuilds them and nothing stale is ever loaded.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from dextog_dist.hand.mjcf_to_urdf import HandAssetError, MjcfConversion, converted_hand
from dextog_dist.hand.spec import HandSpec
from dextog_dist.io import atomic_directory, atomic_write_text, cache_root

_URDF_COPY_VERSION = "1"


@dataclass(frozen=True)
class HandAsset:
    urdf: Path
    urdf_novisual: Path

    def path(self, visual: bool) -> Path:
        return self.urdf if visual else self.urdf_novisual


def _parse_urdf(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as e:
        raise HandAssetError(f"malformed URDF {path}: {e}") from e


def _urdf_copy(src: Path, name: str) -> HandAsset:
    """Copy a URDF into the cache with absolute mesh paths, plus its visual-free variant."""
    root = _parse_urdf(src)
    if root.tag != "robot":
        raise HandAssetError(f"{src}: root element is <{root.tag}>, expected <robot>")
    meshes = []
    for m in root.iter("mesh"):
        fn = m.get("filename")
        if not fn:
            raise HandAssetError(f"{src}: a <mesh> has no filename")
        p = Path(fn.removeprefix("file://"))
        p = p if p.is_absolute() else (src.parent / p)
        if not p.is_file():
            raise HandAssetError(f"{src}: mesh file not found: {p}")
        meshes.append((m, p.resolve()))
    h = hashlib.sha256(_URDF_COPY_VERSION.encode() + src.read_bytes())
    for _, p in meshes:
        h.update(p.read_bytes())
    folder = cache_root() / "hands" / f"{name}-{h.hexdigest()[:16]}"
    if not (folder / "hand_novisual.urdf").is_file():
        for m, p in meshes:
            m.set("filename", str(p))
        with atomic_directory(folder) as tmp:
            atomic_write_text(tmp / "hand.urdf", ET.tostring(root, encoding="unicode"))
            for link in root.iter("link"):
                for v in list(link.findall("visual")):
                    link.remove(v)
            atomic_write_text(tmp / "hand_novisual.urdf", ET.tostring(root, encoding="unicode"))
    return HandAsset(folder / "hand.urdf", folder / "hand_novisual.urdf")


def hand_asset(spec: HandSpec) -> HandAsset:
    src = spec.asset.resolve()
    if spec.asset.kind == "mjcf":
        c = converted_hand(MjcfConversion(
            mjcf_path=src, root_body=spec.asset.root_body, root_link=spec.root_link,
            strip_prefix=spec.asset.strip_prefix, visual_groups=spec.asset.visual_groups,
            collision_groups=spec.asset.collision_groups, robot_name=spec.name))
        return HandAsset(c.urdf, c.urdf_novisual)
    return _urdf_copy(src, spec.name)
