"""PartNet-Mobility-format folders for the importer's tests, built with trimesh (nothing is
downloaded; the fixtures ``partnet_bottle`` and ``partnet_stapler`` in tests/conftest.py call
these): y-up meshes of about unit size, the root's fixed joint turning them z-up, part names in
semantics.txt and, for the bottle, mobility_v2.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])  # z (trimesh's axis) -> y


def _obj(mesh, doubled: bool = False) -> str:
    """OBJ text; ``doubled`` writes every face twice, once per winding (as many PartNet meshes)."""
    faces = np.asarray(mesh.faces)
    if doubled:
        faces = np.concatenate([faces, faces[:, ::-1]])
    return "".join(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in mesh.vertices) + \
        "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)


def _hulls_obj(hulls) -> str:
    """A V-HACD-style OBJ: one ``o convex_k`` object per hull, indices running on."""
    text, base = "", 0
    for k, h in enumerate(hulls):
        text += f"o convex_{k}\n" + "".join(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in h.vertices)
        text += "".join(f"f {a + base + 1} {b + base + 1} {c + base + 1}\n" for a, b, c in h.faces)
        base += len(h.vertices)
    return text


def _cyl(r, y0, y1, x=0.0, sections=24):
    import trimesh

    m = trimesh.creation.cylinder(radius=r, height=y1 - y0, sections=sections)
    m.apply_transform(Y_UP)
    m.apply_translation((x, (y0 + y1) / 2, 0.0))
    return m


def _box(lo, hi):
    import trimesh

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(hi - lo, trimesh.transformations.translation_matrix((lo + hi) / 2))


def _link(name, meshes, offset=(0.0, 0.0, 0.0)):
    o = " ".join(f"{v:.9g}" for v in offset)
    vis = "".join(f'<visual name="{label}"><origin xyz="{o}"/><geometry><mesh filename="textured_objs/{f}.obj"/>'
                  f'</geometry></visual>' for label, f in meshes)
    col = "".join(f'<collision><origin xyz="{o}"/><geometry><mesh filename="textured_objs/{f}.obj"/>'
                  f'</geometry></collision>' for _, f in meshes)
    return f'<link name="{name}">{vis}{col}</link>'


def partnet_bottle_folder(root: Path, axis="0 1 0", mobility_axis=(0, 1, 0), semantics=True) -> Path:
    """A capped bottle: body and neck on link_1, the lid on link_0 under a prismatic helper link
    and a continuous joint (PartNet's screw caps); the lid's mesh holds every face twice and the
    neck reaches into the body (faces buried in it)."""
    x = 0.01  # the bottle's axis is off the mesh origin, as in real files
    tex = root / "textured_objs"
    tex.mkdir(parents=True)
    body, neck, lid = _cyl(0.25, -0.5, 0.25, x), _cyl(0.1, 0.2, 0.38, x), _cyl(0.13, 0.36, 0.5, x)
    (tex / "original-1.obj").write_text(_obj(body))
    (tex / "original-2.obj").write_text(_obj(neck))
    (tex / "original-3.obj").write_text(_obj(lid, doubled=True))
    # V-HACD hulls, looser than the meshes by about 3 mm at a 20 cm size (as real ones are).
    (tex / "original-1_vhacd.obj").write_text(_hulls_obj([_cyl(0.265, -0.5, -0.1, x, 16), _cyl(0.265, -0.1, 0.25, x, 16)]))
    (tex / "original-2_vhacd.obj").write_text(_hulls_obj([_cyl(0.115, 0.2, 0.38, x, 16)]))
    (tex / "original-3_vhacd.obj").write_text(_hulls_obj([_cyl(0.145, 0.36, 0.5, x, 16)]))
    o = (x, 0.0, 0.0)
    (root / "mobility.urdf").write_text(
        '<?xml version="1.0"?><robot name="partnet_fixture_bottle"><link name="base"/>'
        + _link("link_0", [("lid-3", "original-3")], offset=(-x, 0, 0))
        + f'<joint name="joint_0" type="continuous"><origin xyz="0 0 0"/><axis xyz="{axis}"/>'
          '<child link="link_0"/><parent link="link_0_helper"/></joint>'
        + _link("link_1", [("body-1", "original-1"), ("neck-2", "original-2")])
        + '<joint name="joint_1" type="fixed"><origin rpy="1.570796326794897 0 -1.570796326794897" xyz="0 0 0"/>'
          '<child link="link_1"/><parent link="base"/></joint><link name="link_0_helper"/>'
        + f'<joint name="joint_2" type="prismatic"><origin xyz="{o[0]} 0 0"/><axis xyz="0 1 0"/>'
          '<child link="link_0_helper"/><parent link="link_1"/><limit lower="0" upper="0.12"/></joint></robot>')
    if semantics:
        (root / "semantics.txt").write_text("link_0 slider+ rotation_lid\nlink_1 free bottle_body\n")
    (root / "mobility_v2.json").write_text(json.dumps([
        {"id": 0, "parent": 1, "joint": "slider", "name": "lid", "parts": [{"id": 3, "name": "lid", "children": []}],
         "jointData": {"axis": {"origin": list(o), "direction": list(mobility_axis)},
                       "limit": {"a": 0, "b": 0.12, "noLimit": False, "rotates": True, "noRotationLimit": True}}},
        {"id": 1, "parent": -1, "joint": "free", "name": "body",
         "parts": [{"id": 1, "name": "body", "children": []}, {"id": 2, "name": "neck", "children": []}],
         "jointData": {}}]))
    return root


def partnet_stapler_folder(root: Path) -> Path:
    """A hinged stapler, modelled closed (PartNet's usual rest): a base plate with a hinge post,
    the arm (lid) on a revolute joint about the width (z) at the back, opening by +q."""
    tex = root / "textured_objs"
    tex.mkdir(parents=True)
    base = _box((-0.5, 0.0, -0.15), (0.5, 0.12, 0.15))
    post = _box((-0.5, 0.12, -0.08), (-0.4, 0.2, 0.08))
    arm = _box((-0.46, 0.16, -0.12), (0.46, 0.3, 0.12))
    hinge = np.array([-0.45, 0.2, 0.0])
    (tex / "original-1.obj").write_text(_obj(base))
    (tex / "original-2.obj").write_text(_obj(post))
    (tex / "original-3.obj").write_text(_obj(arm))
    (root / "mobility.urdf").write_text(
        '<?xml version="1.0"?><robot name="partnet_fixture_stapler"><link name="base"/>'
        + _link("link_0", [("lid-3", "original-3")], offset=tuple(-hinge))
        + f'<joint name="joint_0" type="revolute"><origin xyz="{hinge[0]} {hinge[1]} {hinge[2]}"/>'
          '<axis xyz="0 0 1"/><child link="link_0"/><parent link="link_1"/><limit lower="0" upper="0.6"/></joint>'
        + _link("link_1", [("base-1", "original-1"), ("post-2", "original-2")])
        + '<joint name="joint_1" type="fixed"><origin rpy="1.570796326794897 0 -1.570796326794897" xyz="0 0 0"/>'
          '<child link="link_1"/><parent link="base"/></joint></robot>')
    (root / "semantics.txt").write_text("link_0 hinge lid\nlink_1 free base_body\n")
    return root
