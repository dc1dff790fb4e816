"""The hand surface cloud, contact candidates and self-penetration."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.hand.model import HandModel
from dextog_dist.hand.visual import scene_meshes
from tests.conftest import HANDS


@pytest.mark.parametrize("name", HANDS)
def test_cloud_lies_on_the_visual_meshes_placed_by_fk(random_pose, hand_models, name):
    import trimesh

    hand = hand_models(name, torch.float64)
    pose = random_pose(hand, 2, seed=9)
    link_T = hand.link_poses(pose)
    cloud = hand.surface_points(link_T)
    assert cloud.shape == (2, 1024, 3)
    for b in range(2):
        scene = trimesh.util.concatenate(scene_meshes(hand, link_T[b]))
        _, dist, _ = trimesh.proximity.closest_point(scene, cloud[b].numpy()[::4])
        assert dist.max() < 1e-6


def test_cloud_is_deterministic_and_area_weighted(shadow):
    again = HandModel.from_name("shadow")
    torch.testing.assert_close(again.surface_local, shadow.surface_local)
    counts = torch.bincount(shadow.surface_link, minlength=len(shadow.link_names)).numpy()
    palm, distal = shadow.link_names.index("palm"), shadow.link_names.index("ffdistal")
    assert counts.sum() == 1024
    assert counts[palm] > 4 * counts[distal] > 0


def test_cloud_size_is_configurable_and_validated():
    small = HandModel.from_name("shadow", n_surface_points=256)
    assert small.surface_local.shape == (256, 3)
    with pytest.raises(ValueError, match="n_surface_points"):
        HandModel.from_name("shadow", n_surface_points=0)


def test_gradients_flow_through_the_cloud(random_pose, shadow):
    pose = random_pose(shadow, 2, seed=1)
    q = pose.qpos.clone().requires_grad_(True)
    r = pose.rot6d.clone().requires_grad_(True)
    pose.qpos, pose.rot6d = q, r
    shadow.surface_points(shadow.link_poses(pose)).square().sum().backward()
    assert q.grad.abs().sum() > 0 and r.grad.abs().sum() > 0
    assert torch.isfinite(q.grad).all() and torch.isfinite(r.grad).all()


@pytest.mark.parametrize("name", HANDS)
def test_contact_candidates_sit_on_the_pad_side(hand_models, name):
    hand = hand_models(name)
    link_T = hand.link_poses(hand.named_pose("open"))
    pts, nrm = hand.contact_points(link_T)
    assert pts.shape[1] == sum(c.n for c in hand.spec.contact_links.values())
    # On the collision surface: distance ~0 to the hand's own primitives.
    d = hand.signed_distance(pts, link_T)
    assert d.abs().max() < 1e-4
    # Facing the side the spec asked for.
    for link, c in hand.spec.contact_links.items():
        k = hand.link_names.index(link)
        mask = hand.contact_link == k
        want = link_T.R[0, k] @ torch.tensor(c.normal, dtype=torch.float32)
        want = want / want.norm()
        assert ((nrm[0, mask] @ want) >= c.min_cos - 1e-5).all(), link


@pytest.mark.parametrize("name", HANDS)
def test_self_penetration_zero_for_named_poses(hand_models, name):
    hand = hand_models(name)
    for pose in ("open", "fist"):
        assert hand.self_penetration(hand.link_poses(hand.named_pose(pose))).item() == 0.0


def test_self_penetration_detects_crossed_fingers(shadow):
    pose = shadow.named_pose("open")
    q = pose.qpos.clone()
    ff, mf = shadow.joint_names.index("FFJ3"), shadow.joint_names.index("MFJ3")
    q[0, ff] = -0.1  # index spread toward the middle finger (tips move ~1 cm, the gap is 2 mm)
    q[0, mf] = 0.1   # and the middle toward the index
    pose.qpos = q
    crossed = shadow.self_penetration(shadow.link_poses(pose))
    assert crossed.item() > 1e-3
    # It is differentiable; its gradient spreads the fingers apart and a step reduces it.
    q = q.clone().requires_grad_(True)
    pose.qpos = q
    shadow.self_penetration(shadow.link_poses(pose)).sum().backward()
    g = q.grad[0]
    assert g[ff] < 0 and g[mf] > 0
    pose.qpos = (q - 0.01 * q.grad / q.grad.norm()).detach()
    assert shadow.self_penetration(shadow.link_poses(pose)).item() < crossed.item()


def test_self_collision_pairs_exclude_adjacent_links(shadow):
    L = list(shadow.link_names)
    m = shadow.selfcol_mask
    pairs = {(int(a), int(b)) for a, b in zip(*torch.where(m))}
    link_pairs = {(L[int(shadow.selfcol_link[q])], L[int(shadow.prim_link[k])]) for q, k in pairs}
    assert ("ffdistal", "ffmiddle") not in link_pairs  # parent-child
    assert ("ffproximal", "palm") not in link_pairs  # through the geometry-less knuckle
    assert ("ffdistal", "mfdistal") in link_pairs
    assert ("thdistal", "ffdistal") in link_pairs


@pytest.mark.parametrize("name", HANDS)
def test_self_penetration_gradient_equals_autograd_of_the_definition(random_pose, hand_models, name):
    """The sparse pair pass (broad phase on bounding spheres, then only the candidate pairs)
    against the dense definition: every sample against every primitive, masked."""
    from dextog_dist.hand.primitives import primitive_sdf

    hand = hand_models(name, torch.float64)
    pose = random_pose(hand, 16, seed=12)
    q = pose.qpos.clone().requires_grad_(True)
    pose.qpos = q
    lp = hand.link_poses(pose)
    fast = hand.self_penetration(lp)
    pts = hand.points_on_links(hand.selfcol_local, hand.selfcol_link, lp)
    torch.testing.assert_close(hand.collision_points(lp), pts)
    d = primitive_sdf(pts, *hand.primitive_frames(lp), hand.prim_table)
    ref = (torch.relu(-d) * hand.selfcol_mask).sum(dim=(1, 2))
    assert (ref > 0).sum() >= 4  # random poses do collide
    torch.testing.assert_close(fast, ref)
    w = torch.rand(16, dtype=torch.float64)
    (g_fast,) = torch.autograd.grad((fast * w).sum(), q, retain_graph=True)
    (g_ref,) = torch.autograd.grad((ref * w).sum(), q)
    torch.testing.assert_close(g_fast, g_ref, atol=1e-8, rtol=1e-6)
