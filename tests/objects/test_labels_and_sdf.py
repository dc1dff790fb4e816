"""Labelled parts on the surface with outward normals; the SDF against trimesh; clouds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.objects.conftest import FAMILY_NAMES


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_labels_lie_on_the_surface_with_outward_normals(objects, family):
    import trimesh

    obj = objects(family, 1)
    R, t = obj.link_poses(0.0)
    meshes = []
    for i, link in enumerate(obj.links):
        for m in obj.pieces[link]:
            meshes.append(m.copy().apply_translation(t[0, i].numpy()))
    union = trimesh.util.concatenate(meshes)
    for name in obj.labels:
        pts, nrm = obj.label_points(name, 0.0)
        p, n = pts[0].numpy(), nrm[0].numpy()
        _, dist, _ = trimesh.proximity.closest_point(union, p)
        assert dist.max() < 1e-3, name
        # Outward: a step along the normal leaves the object, a step against it enters.
        out = obj.signed_distance(torch.tensor(p + 2e-3 * n, dtype=torch.float32)[None])[0]
        inn = obj.signed_distance(torch.tensor(p - 1.5e-3 * n, dtype=torch.float32)[None])[0]
        # (Inward steps from samples at a thin part's rim land within a fraction of a millimetre
        # of another face, where the grid's sign may flip: hence 95 % rather than all.)
        assert (out > 0).float().mean() > 0.97 and (inn < 0).float().mean() > 0.95, name


def test_labels_follow_the_joint(objects):
    obj = objects("spray_press", 0)
    rest, _ = obj.label_points("button_top_surface", 0.0)
    pressed, _ = obj.label_points("button_top_surface", obj.joint.upper)
    torch.testing.assert_close(pressed - rest, torch.tensor([0, 0, -obj.joint.upper]).expand_as(rest))
    cap = objects("bottle", 0)
    centre = cap.label_point("cap_centre", torch.tensor([0.0, 2.0]))
    torch.testing.assert_close(centre[0], centre[1])  # on the axis of rotation
    assert abs(float(centre[0, 0])) < 1e-6 and abs(float(centre[0, 1])) < 1e-6


@pytest.mark.parametrize("family", ["bottle", "stapler"])
def test_sdf_agrees_with_trimesh_near_the_surface(objects, family):
    import trimesh

    obj = objects(family, 0)
    q = obj.joint.upper * 0.5
    R, t = obj.link_poses(q)
    meshes = []
    for i, link in enumerate(obj.links):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[0, i].double().numpy(), t[0, i].double().numpy()
        meshes += [m.copy().apply_transform(T) for m in obj.pieces[link]]
    pts, _ = obj.surface_points(q, 1500, seed=3)
    probe = pts[0].double().numpy() + np.random.default_rng(0).normal(scale=0.008, size=(1500, 3))
    inside = np.zeros(len(probe), bool)
    for m in meshes:
        inside |= m.contains(probe)
    # Outside a union of convex pieces the distance is the minimum over the pieces.
    ref = np.min([-trimesh.proximity.signed_distance(m, probe) for m in meshes], axis=0)
    ours = obj.signed_distance(torch.tensor(probe, dtype=torch.float32)[None], q)[0].numpy()
    near = (~inside) & (ref < 0.02)
    assert near.sum() > 500
    assert np.abs(ours[near] - ref[near]).max() < 1e-3
    deep = inside & (ours < 0)
    assert inside.sum() > 100 and deep.sum() / inside.sum() > 0.97  # inside reads negative


def test_sdf_analytic_probes_and_gradient(objects):
    obj = objects("bottle", 0)
    rb = obj.parts_doc["params_mm"]["body_radius"] * 1e-3
    squash = obj.parts_doc["params_mm"]["body_squash"]
    zmid = obj.parts_doc["params_mm"]["body_height"] * 1e-3 * 0.3
    # The side probe sits just above the base, where the body (which may narrow to a waist
    # higher up) has its full radius.
    p = torch.tensor([[[0.0, 0.0, zmid], [rb + 0.01, 0.0, 0.002], [0.0, 0.0, -0.01], [0.0, 0.0, 0.5]]],
                     requires_grad=True)
    d = obj.signed_distance(p)
    dv = d.detach()
    waist = obj.parts_doc["params_mm"]["waist_depth"] * 1e-3
    assert dv[0, 0] < -0.9 * (rb - waist) * squash  # deep inside the body: about the short radius in
    assert abs(float(dv[0, 1]) - 0.01) < 1e-3  # 1 cm outside the side wall (x is the long axis)
    assert abs(float(dv[0, 2]) - 0.01) < 1e-3  # 1 cm below the bottom
    assert dv[0, 3] > 0.1  # far above: positive, large
    (g,) = torch.autograd.grad(d[0, 1], p)
    # The gradient points away from the side wall, with about unit length (trilinear near the
    # bottom edge tilts it by a few degrees).
    assert g[0, 1, 0] > 0.97 and 0.9 < float(g[0, 1].norm()) < 1.1


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_surface_cloud_deterministic_and_on_the_surface(objects, family):
    obj = objects(family, 0)
    a, na = obj.surface_points(0.0, 1024, seed=7)
    b, _ = obj.surface_points(0.0, 1024, seed=7)
    c, _ = obj.surface_points(0.0, 1024, seed=8)
    assert a.shape == (1, 1024, 3)
    torch.testing.assert_close(a, b)
    assert not torch.equal(a, c)
    assert obj.signed_distance(a).abs().max() < 1e-3
    torch.testing.assert_close(na.norm(dim=-1), torch.ones(1, 1024))


def test_partial_view_sees_the_facing_side(objects):
    obj = objects("bottle", 2)
    view = torch.tensor([1.0, 0.0, 0.0])
    part = obj.partial_points(0.0, view=tuple(view.tolist()), n=512)
    full, _ = obj.surface_points(0.0, 512)
    assert part.shape == (1, 512, 3)
    # A camera on +x sees the +x half: the partial cloud sits on that side, the full one does not.
    assert (part[0, :, 0] > -2e-3).float().mean() > 0.95
    assert (full[0, :, 0] < -5e-3).float().mean() > 0.3
    assert obj.signed_distance(part).abs().max() < 1e-3


def test_bad_queries_are_refused(objects):
    obj = objects("pen", 0)
    with pytest.raises(ValueError, match="non-finite"):
        obj.signed_distance(torch.zeros(1, 4, 3), float("nan"))
    with pytest.raises(ValueError, match="B,P,3"):
        obj.signed_distance(torch.zeros(4, 3))
    with pytest.raises(ValueError, match="positive"):
        obj.surface_points(0.0, 0)
    with pytest.raises(ValueError, match="non-zero"):
        obj.partial_points(0.0, view=(0, 0, 0))
    with pytest.raises(KeyError, match="button_top_surface"):
        obj.label_points("lid")


@pytest.mark.parametrize("family", ["bottle", "stapler"])
def test_sdf_cutoff_keeps_penetration_and_its_gradient(objects, family):
    """With cutoff 0 the far points read their bounding-box distance, so the sum of depths
    inside the object, and its gradient, are those of the full lookup; near points are exact.
    depth_inside gives the same sum and gradient."""
    obj = objects(family, 0)
    g = torch.Generator().manual_seed(3)
    pts = (torch.rand(4, 3000, 3, generator=g) - 0.5) * 0.4 + torch.tensor([0, 0, 0.08])
    q = torch.tensor([0.0, 0.3, 0.6, 1.0]) * obj.joint.upper  # the moving part at four states
    a, b = pts.clone().requires_grad_(True), pts.clone().requires_grad_(True)
    full, cut = obj.signed_distance(a, q), obj.signed_distance(b, q, cutoff=0.0)
    assert (full < 0).sum() > 20 and (full > 0.05).sum() > 1000  # both kinds of point are there
    pen_full, pen_cut = torch.relu(-full).sum(-1), torch.relu(-cut).sum(-1)
    torch.testing.assert_close(pen_cut, pen_full)
    (ga,) = torch.autograd.grad(pen_full.sum(), a)
    (gb,) = torch.autograd.grad(pen_cut.sum(), b)
    torch.testing.assert_close(gb, ga)
    assert (cut <= full + 1e-6).all()  # a lower bound everywhere
    near = cut <= 0.0
    torch.testing.assert_close(cut[near], full[near])
    # depth_inside: the same sum and gradient, from a second lookup of the inside points only.
    c = pts.clone().requires_grad_(True)
    depth = obj.depth_inside(c, q)
    torch.testing.assert_close(depth, pen_full)
    (gc,) = torch.autograd.grad(depth.sum(), c)
    torch.testing.assert_close(gc, ga)
    far = pts + 1.0  # nothing inside: zeros that still backpropagate
    far.requires_grad_(True)
    zero = obj.depth_inside(far, q)
    assert zero.tolist() == [0.0] * 4 and torch.autograd.grad(zero.sum(), far)[0].abs().sum() == 0


@pytest.mark.parametrize("family", ["bottle", "spray_press"])
def test_sdf_cutoff_is_exact_just_outside_the_box(objects, family):
    """Trilinear interpolation reads a little below zero just outside the base link's box faces
    (nodes inside the object are mixed in); the cutoff path must still look those points up, so
    every point whose full lookup is at most the cutoff reads the same with the cutoff."""
    obj = objects(family, 0)
    base = obj.sdf_grids()[obj.links[0]]
    lo, hi = base.lo + base.margin, base.lo + base.span - base.margin
    g = torch.Generator().manual_seed(5)
    u = torch.rand(6, 4000, 3, generator=g)
    pts = lo + u * (hi - lo)
    axis = torch.arange(6) % 3  # push each batch out through one face, 0-2 mm past it
    for b in range(6):
        face = lo[axis[b]] if b < 3 else hi[axis[b]]
        step = torch.rand(4000, generator=g) * 2e-3
        pts[b, :, axis[b]] = face - step if b < 3 else face + step
    q = torch.zeros(6)
    full = obj.signed_distance(pts, q)
    assert (base.lower_bound(pts) <= base(pts) + 1e-6).all()  # a bound of what the grid reads
    for cutoff in (0.0, 0.005):
        cut = obj.signed_distance(pts, q, cutoff=cutoff)
        keep = full <= cutoff
        assert keep.sum() > 0
        torch.testing.assert_close(cut[keep], full[keep])


@pytest.mark.parametrize("family", ["spray_press", "spray_trigger", "stapler"])
def test_joint_motion_is_the_way_child_points_move(objects, family):
    """joint_motion at points of the child: the unit direction of their finite-difference motion
    under a small joint step (a slider's axis, a hinge's tangent)."""
    obj = objects(family, 0)
    pts = obj.surface_points(0.0, 64, seed=1)[0][0]
    R, t = obj.link_poses(torch.tensor([0.0, 1e-3], dtype=obj.dtype))
    local = (pts - t[0, 1]) @ R[0, 1]  # the points as child material
    moved = local @ R[1, 1].T + t[1, 1]
    fd = (moved - pts) / (moved - pts).norm(dim=-1, keepdim=True)
    far = (pts - obj._origin).norm(dim=-1) > 5e-3  # off a hinge's axis, where the motion is zero
    way = obj.joint_motion(pts)
    assert torch.allclose(way[far], fd[far], atol=2e-3)  # a 1e-3 step: the hinge's arc bends by ~5e-4
    assert torch.allclose(way[far].norm(dim=-1), torch.ones(int(far.sum()), dtype=way.dtype))


@pytest.mark.parametrize("family", ["spray_press", "stapler"])
def test_points_are_told_apart_by_the_part_they_lie_on(objects, family):
    """on_moving_part: samples of the moving part's label are on it, the base's are not, at rest
    and (for the part's label) with the part moved to its limit."""
    obj = objects(family, 0)
    part = {"spray_press": "button_top_surface", "stapler": "top_surface"}[family]
    pts, nrm = obj.label_points(part, 0.0)
    assert obj.on_moving_part(pts - 1e-3 * nrm).all()  # just inside the part
    moved, mnrm = obj.label_points(part, obj.joint.upper)
    assert obj.on_moving_part(moved - 1e-3 * mnrm, q=obj.joint.upper).all()
    if family == "stapler":
        base, bnrm = obj.label_points("bottom_surface", 0.0)
        assert not obj.on_moving_part(base - 1e-3 * bnrm).any()
    with pytest.raises(ValueError, match="B,P,3"):
        obj.on_moving_part(pts[0])
