"""PartNet-Mobility import on fixture folders the tests build (tests/objects/conftest.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from dextog_dist.objects.partnet import import_partnet
from dextog_dist.objects.validate import ObjectAssetError, import_object


def _sapien_actuates(folder: Path) -> tuple[float, float, float]:
    """Drive the object's one joint to its limit and back in SAPIEN (CPU, no render device)
    -> (limit, q reached, q after returning)."""
    import sapien

    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    scene.set_timestep(1 / 240)
    scene.add_ground(0, render=False)
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    art = loader.load(str(folder / "object_novisual.urdf"))
    (j,) = art.get_active_joints()
    hi = float(min(j.limits[0][1], 1.0))  # a cap's three turns: one radian is enough to see it turn
    j.set_drive_property(stiffness=50, damping=5) if j.type == "revolute" else j.set_drive_property(3000, 50)
    j.set_drive_target(hi)
    for _ in range(480):
        scene.step()
    reached = float(art.qpos[0])
    j.set_drive_target(0.0)
    for _ in range(480):
        scene.step()
    return hi, reached, float(art.qpos[0])


def test_bottle_with_a_helper_link_becomes_one_revolute_cap(partnet_bottle):
    from dextog_dist.objects.library import resolve_object

    rep = import_partnet(partnet_bottle(), "bottle", collision="vhacd", object_id="fixture_bottle")
    obj = resolve_object("fixture_bottle")  # registered: the id works wherever an id does
    assert obj.family == "bottle" and rep.joint == "joint_0"  # the continuous joint; the slider is frozen
    assert obj.joint.type == "revolute" and np.allclose(obj.joint.axis, (0, 0, 1), atol=1e-6)
    assert obj.joint.q_one == pytest.approx(np.pi) and obj.joint.upper == pytest.approx(6 * np.pi)
    pts, _ = obj.surface_points(0.0, 2048)
    lo, hi = pts[0].min(0).values.numpy(), pts[0].max(0).values.numpy()
    assert hi[2] - lo[2] == pytest.approx(0.2, abs=1e-3) and lo[2] == pytest.approx(0.0, abs=1e-3)  # 20 cm, on z = 0
    # The cap centre: on the cap's axis, halfway up the cap; the cap surface is on the cap.
    c = obj.label_point("cap_centre")[0].numpy()
    cap_pts, _ = obj.label_points("cap_surface")
    cz = cap_pts[0, :, 2].numpy()
    assert np.hypot(*c[:2]) < 1e-4 and cz.min() - 1e-3 < c[2] < cz.max() + 1e-3 and cz.min() > 0.16
    # One convex piece per V-HACD hull (2 + 1 on the body, 1 on the cap), mass split by volume.
    assert rep.pieces == {"base": 3, "moving": 1}
    masses = [float(m) for m in __import__("re").findall(r'<mass value="([^"]+)"', (rep.folder / "object.urdf").read_text())]
    assert sum(masses) == pytest.approx(0.3, rel=1e-4) and masses[0] > 5 * masses[1]
    # The lid's doubled faces and the neck's buried faces are gone from the visual mesh.
    assert rep.cleaned["duplicate_faces"] == 96 and rep.cleaned["internal_faces"] > 0
    # The hulls are ~3 mm looser than the visual: the import says so; clouds come from the hulls.
    assert not rep.visual_matches and 2 < rep.visual_gap_mm["p95"] < 5
    import trimesh

    hulls = trimesh.util.concatenate([m.copy().apply_translation(obj.joint.origin if link == "moving" else (0, 0, 0))
                                      for link in obj.links for m in obj.pieces[link]])
    assert float(trimesh.proximity.closest_point(hulls, pts[0].double().numpy())[1].max()) < 1e-5
    # Importing the same again returns the same folder; the id answers import_object too (loop.objects).
    again = import_partnet(partnet_bottle(), "bottle", collision="vhacd", object_id="fixture_bottle")
    assert import_object("fixture_bottle") == rep.folder
    assert again.folder == rep.folder  # the same files and options, though in another folder
    assert _sapien_actuates(rep.folder)[1] > 0.9


def test_stapler_rests_on_its_side_opened_and_closes_by_positive_q(partnet_stapler, monkeypatch):
    from dextog_dist.objects.model import ObjectModel

    src = partnet_stapler()
    rep = import_partnet(src, "stapler", collision="coacd")
    obj = ObjectModel.load(rep.folder)
    # Modelled shut, it rests opened by the family's 8 degrees; the hinge axis is vertical.
    assert obj.joint.q_one == pytest.approx(np.deg2rad(8), rel=1e-4) and abs(obj.joint.axis[2]) > 0.999
    top0, n_top = obj.label_points("top_surface", 0.0)
    bottom, n_bottom = obj.label_points("bottom_surface", 0.0)
    assert float(n_top[0, :, 1].mean()) < -0.9 and float(n_bottom[0, :, 1].mean()) > 0.9  # faces sideways
    top1, _ = obj.label_points("top_surface", obj.joint.q_one)
    # Closing brings the arm's top towards the base's side (+y) at its nose.
    nose = top0[0, :, 0] > 0.03
    assert float(top1[0, nose, 1].mean() - top0[0, nose, 1].mean()) > 0.003
    hi, reached, back = _sapien_actuates(rep.folder)
    assert reached > 0.97 * hi and abs(back) < 0.05 * hi
    # CoACD results are cached by mesh hash: another size decomposes nothing again.
    import coacd

    monkeypatch.setattr(coacd, "run_coacd", lambda *a, **k: pytest.fail("CoACD ran again"))
    other = import_partnet(src, "stapler", collision="coacd", size_mm=120, object_id="stapler_small")
    assert float(np.ptp(ObjectModel.load(other.folder).surface_points(0.0, 1024)[0][0].numpy(), axis=0).max()) \
        == pytest.approx(0.12, abs=1e-3)


@pytest.mark.parametrize("how,match", [
    ("zero_axis", r"mobility.urdf: joint 'joint_0' <axis xyz> is zero"),
    ("mismatched_axis", r"mobility_v2.json: part 0 \(lid\) 'jointData.axis.direction'"),
    ("parts_type", r"mobility_v2.json: entry 0 'parts' must be a list"),
    ("no_semantics", r"no revolute joint moves a part named like a bottle's"),
    ("mass", r"--mass-kg 0: the mass must be a positive number"),
    ("bad_id", r"--id must be a plain name"),
    ("generated_id", r"--id 'bottle_003' has the form of a generated object's id"),
    ("label_part", r"semantics.txt has no part 'handle'"),
    ("label_side", r"--label bottle_body=cap_surface: cap_surface belongs on the moving side"),
    ("no_vhacd", r"--collision vhacd: .*original-3_vhacd.obj is missing"),
    ("out_exists", r"--out .* exists and is not empty"),
])
def test_importer_refuses_what_is_wrong_but_plausible(partnet_bottle, tmp_path, how, match):
    from dextog_dist.io import cache_root

    kw = {"collision": "vhacd"}
    if how == "zero_axis":
        src = partnet_bottle(axis="0 0 0")
    elif how == "mismatched_axis":
        src = partnet_bottle(mobility_axis=(1, 0, 0))
    elif how == "no_semantics":
        src = partnet_bottle(semantics=False)
    else:
        src = partnet_bottle()
    if how == "parts_type":
        doc = json.loads((src / "mobility_v2.json").read_text())
        doc[0]["parts"] = "lid"
        (src / "mobility_v2.json").write_text(json.dumps(doc))
    kw.update({"mass": {"mass_kg": 0}, "bad_id": {"object_id": "../../x"}, "generated_id": {"object_id": "bottle_003"},
               "label_part": {"labels": ["handle=cap_surface"]}, "label_side": {"labels": ["bottle_body=cap_surface"]},
               "out_exists": {"out": tmp_path}}.get(how, {}))
    if how == "no_vhacd":
        (src / "textured_objs" / "original-3_vhacd.obj").unlink()
    with pytest.raises(ObjectAssetError, match=match):  # PartNetError, or the id check both importers share
        import_partnet(src, "bottle", **kw)
    assert not (cache_root().parent / "x").exists()  # nothing written outside the cache


def _copy(tmp_path: Path, family: str, name: str) -> tuple[Path, dict]:
    from dextog_dist.objects.export import generated_object

    dest = tmp_path / name
    shutil.copytree(generated_object(family, 0), dest)
    return dest, json.loads((dest / "parts.json").read_text())


@pytest.mark.parametrize("how,match", [
    ("millimetres", r"parts.json: parts.top_surface.points lie .* mm from link 'arm'"),
    ("flipped_axis", r"parts.json: joint 'axis' .* is not the URDF's <axis xyz>"),
    ("zero_urdf_axis", r"object.urdf: joint 'arm_joint': <axis xyz> is zero"),
    ("inertial_mass", r"object.urdf: link 'base' <inertial><mass value> must be a positive number"),
    ("no_task_label", r"a stapler needs the labels \['top_surface', 'bottom_surface'\] for stapler_click"),
])
def test_plain_import_refuses_mismatched_folders(tmp_path, how, match):
    src, parts = _copy(tmp_path, "stapler", how)
    urdf = (src / "object.urdf").read_text()
    if how == "millimetres":
        parts["parts"]["top_surface"]["points"] = (1000 * np.asarray(parts["parts"]["top_surface"]["points"])).tolist()
    elif how == "flipped_axis":
        parts["joint"]["axis"] = (-np.asarray(parts["joint"]["axis"])).tolist()
    elif how == "zero_urdf_axis":
        urdf = __import__("re").sub(r'<axis xyz="[^"]+"', '<axis xyz="0 0 0"', urdf)
    elif how == "inertial_mass":
        urdf = __import__("re").sub(r'<mass value="[^"]+"', '<mass value="0"', urdf, count=1)
    elif how == "no_task_label":
        del parts["parts"]["bottom_surface"]
    (src / "object.urdf").write_text(urdf)
    (src / "parts.json").write_text(json.dumps(parts))
    with pytest.raises(ObjectAssetError, match=match):
        import_object(src)


def test_plain_import_of_a_partnet_folder_names_the_converter(partnet_bottle):
    with pytest.raises(ObjectAssetError, match=r"is a PartNet-Mobility folder \(mobility.urdf\): convert it with `dextog objects import-partnet"):
        import_object(partnet_bottle())
