"""The converted URDF: cache keyed by source hash, visual-free variant, bad assets."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from dextog_dist.hand.assets import hand_asset
from dextog_dist.hand.mjcf_to_urdf import HandAssetError, MjcfConversion, converted_hand, source_hash
from dextog_dist.hand.spec import load_spec
from dextog_dist.urdf import read_urdf
from tests.conftest import HANDS


def _shadow_conversion(mjcf: Path) -> MjcfConversion:
    s = load_spec("shadow")
    return MjcfConversion(mjcf, s.asset.root_body, s.root_link, s.asset.strip_prefix, robot_name="shadow")


def test_conversion_is_cached_by_source_hash(tmp_path: Path):
    src = load_spec("shadow").asset.resolve()
    assets = src.parent.parent  # envs/assets: hand/ and stls/ side by side
    copy = tmp_path / "assets"
    shutil.copytree(assets / "hand", copy / "hand")
    shutil.copytree(assets / "stls" / "hand", copy / "stls" / "hand")
    mjcf = copy / "hand" / src.name
    first = converted_hand(_shadow_conversion(mjcf))
    stamp = first.urdf.stat().st_mtime_ns
    again = converted_hand(_shadow_conversion(mjcf))
    assert again.folder == first.folder and again.urdf.stat().st_mtime_ns == stamp  # not rebuilt
    # Editing the source (a joint range) changes the hash and the output.
    robot = copy / "hand" / "robot.xml"
    robot.write_text(robot.read_text().replace('range="-0.349 0.349" user="1103"', 'range="-0.2 0.2" user="1103"'))
    changed = converted_hand(_shadow_conversion(mjcf))
    assert changed.folder != first.folder
    assert 'lower="-0.2"' in changed.urdf.read_text()


@pytest.mark.parametrize("name", HANDS)
def test_visual_free_variant(hand_models, name):
    hand = hand_models(name)
    full = read_urdf(hand.asset.urdf)
    novis = read_urdf(hand.asset.urdf_novisual)
    assert full.visuals and not novis.visuals
    assert len(full.collisions) == len(novis.collisions)
    assert full.links == novis.links and full.joints == novis.joints
    assert "<visual" not in hand.asset.urdf_novisual.read_text()


def test_converted_shadow_keeps_mjcf_collision_primitives(shadow):
    kinds = {g.kind for g in read_urdf(shadow.asset.urdf).collisions}
    assert kinds == {"capsule", "box"}
    assert len(shadow.primitives) == 19  # 16 capsules + 3 boxes below the wrist in the MJCF


def test_malformed_mjcf_is_reported(tmp_path: Path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='a'><geom type='sphere'/></body></worldbody")
    with pytest.raises(HandAssetError, match="could not compile"):
        converted_hand(MjcfConversion(bad, "a", "root"))
    with pytest.raises(HandAssetError, match="not found"):
        converted_hand(MjcfConversion(tmp_path / "missing.xml", "a", "root"))


def test_unknown_root_body_is_named():
    src = load_spec("shadow").asset.resolve()
    with pytest.raises(HandAssetError, match="robot0:nope"):
        converted_hand(MjcfConversion(src, "robot0:nope", "root"))


def test_malformed_urdf_and_missing_mesh(tmp_path: Path):
    from dextog_dist.hand.spec import AssetSpec
    import dataclasses

    spec = load_spec("allegro")
    src = spec.asset.resolve()
    # A truncated URDF.
    broken = tmp_path / "broken.urdf"
    broken.write_text(src.read_text()[:500])
    with pytest.raises(HandAssetError, match="malformed URDF"):
        hand_asset(dataclasses.replace(spec, asset=AssetSpec(kind="urdf", path=str(broken))))
    # A URDF whose mesh file is missing: the error names the file.
    tree = ET.parse(src)
    for m in tree.getroot().iter("mesh"):
        m.set("filename", str(src.parent / m.get("filename")))
    tree.getroot().find("link/visual/geometry/mesh").set("filename", str(tmp_path / "gone.obj"))
    missing = tmp_path / "missing_mesh.urdf"
    tree.write(missing)
    with pytest.raises(HandAssetError, match="gone.obj"):
        hand_asset(dataclasses.replace(spec, asset=AssetSpec(kind="urdf", path=str(missing))))


def test_source_hash_is_stable():
    c = _shadow_conversion(load_spec("shadow").asset.resolve())
    assert source_hash(c) == source_hash(c)


@pytest.mark.parametrize("suffix,content", [(".stl", b"solid nonsense\n this is not a mesh\n"), (".obj", b"v nan nan nan\nf 1 1 1\n")])
def test_malformed_mesh_is_named(tmp_path: Path, suffix, content):
    import dataclasses

    from dextog_dist.hand.model import HandModel
    from dextog_dist.hand.spec import AssetSpec

    spec = load_spec("allegro")
    src = spec.asset.resolve()
    bad_mesh = tmp_path / f"broken{suffix}"
    bad_mesh.write_bytes(content)
    tree = ET.parse(src)
    for m in tree.getroot().iter("mesh"):
        m.set("filename", str(src.parent / m.get("filename")))
    tree.getroot().find("link/visual/geometry/mesh").set("filename", str(bad_mesh))
    urdf = tmp_path / "bad_mesh.urdf"
    tree.write(urdf)
    with pytest.raises(HandAssetError, match=f"broken{suffix}"):
        HandModel(dataclasses.replace(spec, asset=AssetSpec(kind="urdf", path=str(urdf))))
