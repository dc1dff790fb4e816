"""Analytic signed distances against trimesh on meshes of the same primitives."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dextog_dist.hand.geometry import primitive_mesh
from dextog_dist.hand.primitives import Primitive, PrimitiveTable, hand_sdf, primitive_sdf
from tests.conftest import HANDS


def _rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


CASES = [
    Primitive("l", "capsule", np.eye(4), (0.01, 0.02, 0.0)),
    Primitive("l", "capsule", np.eye(4), (0.012, 0.0, 0.0)),  # a sphere
    Primitive("l", "box", np.eye(4), (0.03, 0.011, 0.05)),
    Primitive("l", "cylinder", np.eye(4), (0.015, 0.025, 0.0)),
]


def _posed(p: Primitive, seed: int) -> Primitive:
    T = np.eye(4)
    T[:3, :3] = _rotation(seed)
    T[:3, 3] = np.random.default_rng(seed + 100).normal(scale=0.02, size=3)
    return Primitive(p.link, p.kind, T, p.params)


def _query(seed: int, n: int = 400) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=0.04, size=(n, 3))


@pytest.mark.parametrize("k", range(len(CASES)))
def test_sdf_agrees_with_trimesh(k):
    import trimesh

    prim = _posed(CASES[k], seed=k)
    mesh = primitive_mesh(prim)
    pts = _query(k) + prim.origin[:3, 3]
    ref = -trimesh.proximity.signed_distance(mesh, pts)  # trimesh: positive inside
    table = PrimitiveTable([prim.kind], torch.tensor([prim.params], dtype=torch.float64))
    T = torch.tensor(prim.origin)[None, None]
    P = torch.tensor(pts)[None]
    ours = hand_sdf(P, T[..., :3, :3], T[..., :3, 3], table)[0].numpy()
    # The differentiable path (nearest primitive recomputed in its frame) gives the same values.
    with_grad = hand_sdf(P.clone().requires_grad_(True), T[..., :3, :3], T[..., :3, 3], table)[0].detach().numpy()
    np.testing.assert_allclose(with_grad, ours, atol=0)
    assert (ref < 0).any() and (ref > 0).any(), "the query must probe both sides"
    np.testing.assert_allclose(ours, ref, atol=5e-4)
    assert ((ours < 0) == (ref < 0)).mean() > 0.99


def test_sign_and_value_on_analytic_points():
    params = torch.tensor([[0.01, 0.02, 0.0], [0.03, 0.02, 0.01]], dtype=torch.float64)
    table = PrimitiveTable(["capsule", "box"], params)
    frames = torch.eye(4, dtype=torch.float64).repeat(1, 2, 1, 1)
    frames[0, 1, 0, 3] = 1.0  # the box sits 1 m away along x
    pts = torch.tensor([[[0, 0, 0], [0, 0, 0.03], [0, 0.05, 0], [1.0, 0, 0], [1.0, 0, 0.05]]], dtype=torch.float64)
    d = primitive_sdf(pts, frames[..., :3, :3], frames[..., :3, 3], table)[0]
    torch.testing.assert_close(d[:, 0], torch.tensor([-0.01, 0.0, 0.04, 0.99, (1.0 ** 2 + 0.03 ** 2) ** 0.5 - 0.01],
                                                     dtype=torch.float64), atol=1e-6, rtol=0)
    torch.testing.assert_close(d[3:, 1], torch.tensor([-0.01, 0.04], dtype=torch.float64), atol=1e-6, rtol=0)


@pytest.mark.parametrize("name", HANDS)
def test_hand_sdf_is_the_union_of_its_primitive_meshes(random_pose, hand_models, name):
    import trimesh

    hand = hand_models(name, torch.float64)
    pose = random_pose(hand, 1, seed=11, wrist=False)
    link_T = hand.link_poses(pose)
    R, t = hand.primitive_frames(link_T)
    meshes = []
    for prim, Rk, tk in zip(hand.primitives, R[0].numpy(), t[0].numpy()):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rk, tk
        m = primitive_mesh(Primitive(prim.link, prim.kind, np.eye(4), prim.params))
        m.apply_transform(T)
        meshes.append(m)
    # Query points near the hand: its own surface cloud pushed in and out along random offsets.
    cloud = hand.surface_points(link_T)[0].numpy()
    pts = cloud[::8] + np.random.default_rng(0).normal(scale=0.006, size=cloud[::8].shape)
    ref = np.min([-trimesh.proximity.signed_distance(m, pts) for m in meshes], axis=0)
    ours = hand.signed_distance(torch.tensor(pts)[None], link_T)[0].numpy()
    assert (ref < 0).sum() > 5
    np.testing.assert_allclose(ours, ref, atol=5e-4)


def test_sdf_gradient_is_a_unit_vector_outside(random_pose, shadow):
    pose = random_pose(shadow, 2, seed=2)
    link_T = shadow.link_poses(pose)
    pts = (shadow.surface_points(link_T) + 0.02 * torch.randn(2, 1024, 3)).detach().requires_grad_(True)
    d = shadow.signed_distance(pts, link_T)
    (g,) = torch.autograd.grad(d.sum(), pts)
    assert torch.isfinite(g).all()
    outside = d.detach() > 1e-3
    torch.testing.assert_close(g.norm(dim=-1)[outside], torch.ones(int(outside.sum())), atol=1e-3, rtol=0)


def test_gradients_flow_from_sdf_to_the_pose(random_pose, shadow):
    pose = random_pose(shadow, 3, seed=4)
    qpos = pose.qpos.clone().requires_grad_(True)
    trans = pose.trans.clone().requires_grad_(True)
    pose.qpos, pose.trans = qpos, trans
    link_T = shadow.link_poses(pose)
    pts = shadow.surface_points(link_T).detach()[:, ::4] + 0.002
    pen = torch.relu(-shadow.signed_distance(pts, link_T)).sum()
    pen.backward()
    assert torch.isfinite(qpos.grad).all() and qpos.grad.abs().sum() > 0
    assert torch.isfinite(trans.grad).all()


def test_sapien_capsules_match_our_primitives(shadow):
    """SAPIEN (x-axis capsules) and our primitives (z-axis) must describe the same geometry."""
    sapien = pytest.importorskip("sapien")
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    art = loader.load(str(shadow.asset.urdf_novisual))
    art.set_qpos(np.zeros(art.dof))  # link poses are computed from qpos
    R, t = shadow.primitive_frames(shadow.link_poses(shadow.reference_pose(1)))
    ours = np.zeros((len(shadow.primitives), 4, 4))
    ours[:, :3, :3], ours[:, :3, 3] = R[0].numpy(), t[0].numpy()
    for link in art.get_links():
        for shape in link.get_collision_shapes():
            if type(shape).__name__ != "PhysxCollisionShapeCapsule":
                continue
            world = (link.entity_pose * shape.local_pose).to_transformation_matrix()
            axis = world[:3, 0]  # SAPIEN's capsule axis
            match = [k for k, p in enumerate(shadow.primitives)
                     if p.link == link.name and np.allclose(ours[k, :3, 3], world[:3, 3], atol=1e-6)]
            assert len(match) == 1, link.name
            k = match[0]
            assert abs(abs(ours[k, :3, 2] @ axis) - 1) < 1e-6
            assert np.isclose(shape.radius, shadow.primitives[k].params[0])
            assert np.isclose(shape.half_length, shadow.primitives[k].params[1])


def _reference_sdf(points, R, t, table):
    """The plain definition: every point in every primitive's frame, exact formula, minimum."""
    from dextog_dist.hand.primitives import box_sdf, capsule_sdf, cylinder_sdf, to_local

    local = to_local(points, R, t)  # B,K,P,3
    prm = table.params[None, :, None, :]  # 1,K,1,3
    d = torch.where(table.kind[None, :, None] == 0, capsule_sdf(local, prm[..., 0], prm[..., 1]),
                    torch.where(table.kind[None, :, None] == 1, cylinder_sdf(local, prm[..., 0], prm[..., 1]),
                                box_sdf(local, prm)))
    return d.amin(1)


@pytest.mark.parametrize("name", HANDS)
def test_fast_sdf_value_and_gradient_equal_the_plain_definition(random_pose, hand_models, name):
    hand = hand_models(name, torch.float64)
    pose = random_pose(hand, 3, seed=6)
    q = pose.qpos.clone().requires_grad_(True)
    pose.qpos = q
    lp = hand.link_poses(pose)
    pts = (hand.surface_points(lp).detach()[:, ::3] + 0.01 * torch.randn(3, 342, 3, dtype=torch.float64))
    pts.requires_grad_(True)
    R, t = hand.primitive_frames(lp)
    fast = hand.signed_distance(pts, lp)
    ref = _reference_sdf(pts, R, t, hand.prim_table)
    # The dense pass expands |p - c|^2, which cancels: values agree to 1e-7 m in fp64.
    torch.testing.assert_close(fast, ref, atol=1e-7, rtol=0)
    w = torch.randn_like(ref)
    g_fast = torch.autograd.grad((fast * w).sum(), (pts, q), retain_graph=True)
    g_ref = torch.autograd.grad((ref * w).sum(), (pts, q))
    for a, b in zip(g_fast, g_ref):
        torch.testing.assert_close(a, b, atol=1e-8, rtol=1e-6)
    with torch.no_grad():  # the no-grad path returns the same values
        torch.testing.assert_close(hand.signed_distance(pts, lp), fast.detach(), atol=0, rtol=0)


def test_segment_distance_matches_dense_sampling():
    """Random segments, parallel ones, crossing ones and points against the minimum over 400 x
    400 samples of the two segments (which can only read higher, by at most a sample step)."""
    from dextog_dist.hand.primitives import segment_distance

    g = torch.Generator().manual_seed(4)
    p1, d1, p2, d2 = (torch.randn(64, 3, generator=g, dtype=torch.float64) for _ in range(4))
    d2[:8] = 0.5 * d1[:8]  # parallel
    d1[8:12] = 0.0  # a point and a segment
    d1[12:14], d2[12:14] = 0.0, 0.0  # two points
    p2[14:18] = p1[14:18] + 0.5 * d1[14:18] - 0.5 * d2[14:18]  # crossing at their midpoints: 0
    d = segment_distance(p1, d1, p2, d2)
    s = torch.linspace(0, 1, 400, dtype=torch.float64)
    a = p1[:, None] + s[None, :, None] * d1[:, None]  # 64,400,3
    b = p2[:, None] + s[None, :, None] * d2[:, None]
    dense = torch.cdist(a, b).flatten(1).amin(1)
    step = (d1.norm(dim=-1) + d2.norm(dim=-1)) / 399
    assert (d <= dense + 1e-9).all() and (dense - d <= step + 1e-9).all()
    torch.testing.assert_close(d[14:18], torch.zeros(4, dtype=torch.float64), atol=1e-9, rtol=0)


@pytest.mark.parametrize("name", HANDS)
def test_depth_inside_equals_the_penetration_of_the_plain_definition(random_pose, hand_models, name):
    """hand.depth_inside (broad phase on bounding spheres, deepest primitive per point) against
    sum relu(-d) of the plain union distance: value, and gradient to the points and the joints."""
    hand = hand_models(name, torch.float64)
    pose = random_pose(hand, 4, seed=8)
    q = pose.qpos.clone().requires_grad_(True)
    pose.qpos = q
    lp = hand.link_poses(pose)
    g = torch.Generator().manual_seed(2)
    pts = hand.surface_points(lp).detach()[:, ::2] + 0.008 * torch.randn(4, 512, 3, generator=g, dtype=torch.float64)
    pts.requires_grad_(True)
    ref = torch.relu(-_reference_sdf(pts, *hand.primitive_frames(lp), hand.prim_table)).sum(-1)
    fast = hand.depth_inside(pts, lp)
    assert (ref > 0).all()  # every hand has points inside
    torch.testing.assert_close(fast, ref, atol=1e-9, rtol=1e-7)
    w = torch.rand(4, generator=g, dtype=torch.float64)
    g_fast = torch.autograd.grad((fast * w).sum(), (pts, q), retain_graph=True)
    g_ref = torch.autograd.grad((ref * w).sum(), (pts, q))
    for a, b in zip(g_fast, g_ref):
        torch.testing.assert_close(a, b, atol=1e-8, rtol=1e-6)
    assert hand.depth_inside(pts.detach() + 1.0, lp).tolist() == [0.0] * 4  # far away: nothing inside


@pytest.mark.parametrize("k", range(len(CASES)))
def test_gradient_of_each_primitive_kind_matches_autograd_of_the_definition(k):
    prim = _posed(CASES[k], seed=k)
    table = PrimitiveTable([prim.kind], torch.tensor([prim.params], dtype=torch.float64))
    T = torch.tensor(prim.origin)[None, None].requires_grad_(True)
    P = torch.tensor(_query(k) + prim.origin[:3, 3])[None].requires_grad_(True)
    R, t = T[..., :3, :3], T[..., :3, 3]
    w = torch.randn(1, P.shape[1], dtype=torch.float64)
    fast = (hand_sdf(P, R, t, table) * w).sum()
    ref = (_reference_sdf(P, R, t, table) * w).sum()
    for a, b in zip(torch.autograd.grad(fast, (P, T)), torch.autograd.grad(ref, (P, T))):
        torch.testing.assert_close(a, b, atol=1e-8, rtol=1e-6)


def test_lowest_point_of_each_primitive_kind_is_its_mesh_lowest_vertex():
    """lowest_z of posed primitives (all kinds in one table, several poses) equals the lowest
    vertex of their fine meshes; upright and lying capsules hand-checked; it has gradients."""
    from dextog_dist.hand.primitives import lowest_z

    kinds = ["capsule", "capsule", "cylinder", "box"]
    order = [0, 1, 3, 2]  # CASES as capsules, cylinders, boxes
    params = torch.tensor([CASES[i].params for i in order], dtype=torch.float64)
    table = PrimitiveTable(kinds, params)
    for seed in range(3):
        posed = [_posed(CASES[i], seed=10 * seed + i) for i in order]
        T = torch.tensor(np.stack([p.origin for p in posed]))[None].requires_grad_(True)
        low = lowest_z(T[..., :3, :3], T[..., :3, 3], table)[0]
        ref = [primitive_mesh(p).vertices[:, 2].min() for p in posed]
        # Tessellation: the meshes' vertices lie on the surface, so they sit at most ~1 mm high.
        assert (low.detach().numpy() <= np.array(ref) + 1e-9).all()
        np.testing.assert_allclose(low.detach().numpy(), ref, atol=1e-3)
        (g,) = torch.autograd.grad(low.sum(), T)
        assert torch.isfinite(g).all() and (g[..., 2, 3] == 1).all()  # one for one with height
    # Capsule radius 1 cm, half length 2 cm at height 5 cm: upright its cap reaches 2 cm, lying 4 cm.
    one = PrimitiveTable(["capsule"], torch.tensor([[0.01, 0.02, 0.0]], dtype=torch.float64))
    t = torch.tensor([[[0.0, 0.0, 0.05]]], dtype=torch.float64)
    lying = torch.tensor([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=torch.float64)  # local z -> world -y
    for R, z in ((torch.eye(3, dtype=torch.float64), 0.02), (lying, 0.04)):
        torch.testing.assert_close(lowest_z(R[None, None], t, one), torch.tensor([[z]], dtype=torch.float64))


def test_inflated_primitives_count_the_points_within_the_margin():
    """Grown by 1 mm, each kind holds a point 0.4 mm off its side by 0.6 mm and one 1.5 mm off
    not at all; the real primitives hold neither."""
    from dextog_dist.hand.primitives import depth_inside, inflated

    table = PrimitiveTable(["capsule", "cylinder", "box"],
                           torch.tensor([[0.01, 0.02, 0.0], [0.015, 0.025, 0.0], [0.03, 0.011, 0.05]],
                                        dtype=torch.float64))
    grown = inflated(table, 1e-3)
    torch.testing.assert_close(grown.params, table.params + torch.tensor([[1e-3, 0, 0], [1e-3, 0, 0], [1e-3] * 3],
                                                                          dtype=torch.float64))
    assert grown.kind.tolist() == table.kind.tolist() and table.params[0, 0] == 0.01  # a copy
    # Each primitive alone at the origin; its side along +x: capsule/cylinder radius, box half x.
    R, t = torch.eye(3, dtype=torch.float64)[None, None], torch.zeros(1, 1, 3, dtype=torch.float64)
    for k, side in enumerate((0.01, 0.015, 0.03)):
        one = PrimitiveTable([["capsule", "cylinder", "box"][k]], table.params[k:k + 1])
        pts = torch.tensor([[side + 4e-4, 0, 0], [side + 1.5e-3, 0, 0]], dtype=torch.float64)
        assert float(depth_inside(pts, R, t, one)) == 0.0
        torch.testing.assert_close(depth_inside(pts, R, t, inflated(one, 1e-3)),
                                   torch.tensor([6e-4], dtype=torch.float64), atol=1e-9, rtol=0)
