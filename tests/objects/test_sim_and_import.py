"""Objects in SAPIEN, the importer, the benchmark set and the show command."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from dextog_dist.objects.export import generated_object
from dextog_dist.objects.library import FAMILY_ORDER, benchmark_set
from dextog_dist.objects.validate import ObjectAssetError, import_object
from tests.objects.conftest import FAMILY_NAMES


def _load(family: str, fix_root: bool, z: float):
    """A SAPIEN CPU scene with a ground plane and the family's object (visual-free URDF)."""
    import sapien

    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    scene.set_timestep(1 / 240)
    scene.add_ground(0, render=False)
    loader = scene.create_urdf_loader()
    loader.fix_root_link = fix_root
    art = loader.load(str(generated_object(family, 0) / "object_novisual.urdf"))
    art.set_root_pose(sapien.Pose([0, 0, z]))
    return scene, art


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_joint_reaches_its_limit_and_returns_in_sapien(family):
    scene, art = _load(family, fix_root=True, z=0.001)
    (j,) = art.get_active_joints()
    lo, hi = j.limits[0]
    assert lo == 0 and hi > 0
    # Stiff enough that gravity on a pump head or button (a few grams) moves it < 5 % of a stroke.
    j.set_drive_property(stiffness=50, damping=5) if j.type == "revolute" else j.set_drive_property(3000, 50)
    j.set_drive_target(hi)
    for _ in range(480):
        scene.step()
    assert art.qpos[0] > 0.97 * hi
    j.set_drive_target(0.0)
    for _ in range(480):
        scene.step()
    assert abs(art.qpos[0]) < 0.05 * hi


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_free_drop_is_stable(family):
    scene, art = _load(family, fix_root=False, z=0.05)
    for _ in range(720):  # 3 s
        scene.step()
    p = art.root_pose.p
    assert np.isfinite(p).all() and np.isfinite(art.qpos).all()
    assert -0.01 < p[2] < 0.06 and np.linalg.norm(p[:2]) < 0.1  # it landed, near where it fell
    assert np.linalg.norm(art.root_linear_velocity) < 0.05  # and came to rest


def test_importer_round_trips_a_generated_object(tmp_path: Path):
    from dextog_dist.objects.model import ObjectModel

    src = tmp_path / "mine"
    shutil.copytree(generated_object("pen", 3), src)
    (src / "object_novisual.urdf").unlink()  # external objects need not bring it
    dest = import_object(src)
    assert (dest / "object_novisual.urdf").is_file()
    a, b = ObjectModel.generated("pen", 3), ObjectModel.load(dest)
    assert a.joint == b.joint and sorted(a.labels) == sorted(b.labels)
    np.testing.assert_allclose(a.surface_points(0.0, 256)[0].numpy(), b.surface_points(0.0, 256)[0].numpy())


@pytest.mark.parametrize("how,match", [
    ("missing_mesh", "arm_0.obj"),
    ("no_joint", "no movable joint"),
    ("parts_list", "'parts' must be a mapping"),
    ("mass_zero", "'mass_kg' must be a positive number"),
    ("bad_id", "plain name"),
    ("bad_label", "top_surface"),
    ("nan_vertex", "non-finite"),
    ("concave", "not convex"),
    ("huge", "absurd scale"),
    ("tiny", "absurd scale"),
])
def test_importer_rejects_broken_objects(broken_object, tmp_path: Path, how, match):
    with pytest.raises(ObjectAssetError, match=match) if how != "missing_mesh" else pytest.raises(Exception, match=match):
        import_object(broken_object(tmp_path, how))


def test_benchmark_set_and_split():
    entries = benchmark_set()
    assert len(entries) == 80 and len({e.object_id for e in entries}) == 80
    for f in FAMILY_ORDER:
        mine = [e for e in entries if e.family == f]
        assert len(mine) == 16 and 1 <= sum(e.split == "unseen" for e in mine) <= 2
    assert sum(e.split == "unseen" for e in entries) == 8
    assert benchmark_set() == entries  # fixed
    with pytest.raises(ValueError, match="unknown families"):
        benchmark_set(("teapot",))


def test_objects_show_and_build_commands(tmp_path: Path):
    from dextog_dist.cli import main

    out = tmp_path / "sheet.png"
    assert main(["objects", "show", "spray_trigger", "2", "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert main(["objects", "build", "--families", "pen", "--per-family", "2", "--no-sdf"]) == 0


def test_every_benchmark_object_is_a_valid_folder():
    from dextog_dist.objects.validate import validate_object_folder

    for e in benchmark_set():
        asset = validate_object_folder(generated_object(e.family, e.seed))
        assert asset.parts["id"] == e.object_id and asset.urdf_novisual is not None
