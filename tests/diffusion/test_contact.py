"""Contact maps on a sphere, and test-time adaptation lowering its own objective."""

from __future__ import annotations

import math

import torch

from dextog_dist.config import DiffusionConfig
from dextog_dist.diffusion.contact import adapt, consistency, contact_map


def _sphere(n=2000, r=0.05):
    """n points on a sphere of radius r, the north pole among them."""
    v = torch.randn(n, 3, generator=torch.Generator().manual_seed(0))
    v[0] = torch.tensor([0.0, 0.0, 1.0])
    return r * v / v.norm(dim=-1, keepdim=True)


def test_contact_map_on_a_sphere_follows_the_distance_to_the_hand():
    obj = _sphere()
    delta = 0.004  # one hand point 4 mm above the north pole
    hand = torch.tensor([[0.0, 0.0, 0.05 + delta]])
    cm = contact_map(obj[None], hand[None], scale=100.0)[0]
    # exactly 2 - 2 sigmoid(100 d), d the distance from each surface point to the hand point
    d = (obj - hand).norm(dim=-1)
    assert torch.allclose(cm, 2 - 2 * torch.sigmoid(100 * d), atol=1e-6)
    north = obj[:, 2].argmax()
    assert abs(float(cm[north]) - (2 - 2 / (1 + math.exp(-100 * delta)))) < 0.01
    assert float(cm[obj[:, 2].argmin()]) < 1e-3  # the south pole, 10 cm away
    # monotone in the polar angle: the nearer the pole, the higher the value
    order = torch.argsort(obj[:, 2], descending=True)
    assert (cm[order][1:] <= cm[order][:-1] + 1e-6).all()
    # a hand point on the surface gives 1 there
    assert abs(float(contact_map(obj[None], obj[north][None, None], 100.0)[0, north]) - 1.0) < 1e-6


def test_adaptation_lowers_its_own_objective_on_a_constructed_grasp(shadow, objects):
    from dextog_dist.diffusion.baselines import GraspTTA
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q, BOTTLE_WRAP_R, BOTTLE_WRAP_T
    from dextog_dist.pose import GraspPose

    torch.manual_seed(0)
    cfg = DiffusionConfig(object_points=128, hand_points=64, hidden=64, units=1, point_feature=32, text_feature=32)
    model = GraspTTA(shadow, cfg, 16).eval()
    bottle = objects("bottle", 0)
    cloud = bottle.surface_points(0.0, 128, seed=0)[0][0]
    origin = model.frame_origin(cloud[None])
    grasp = GraspPose.from_matrix(torch.tensor([BOTTLE_WRAP_R]), torch.tensor([BOTTLE_WRAP_T]),
                                  torch.tensor([BOTTLE_WRAP_Q]))
    x = model.encode_pose(grasp, origin)
    x = torch.cat([x, x + 0.05 * torch.randn(3, x.shape[1], generator=torch.Generator().manual_seed(1))])
    obj = (cloud - origin)[None]
    before = consistency(model, x, obj.expand(4, -1, -1))
    out, rep = adapt(model, x, obj, steps=15, lr=0.01)
    after = consistency(model, out, obj.expand(4, -1, -1))
    assert torch.allclose(rep["before"], before, atol=1e-5)
    assert (after <= before + 1e-7).all() and float(after.mean()) < 0.9 * float(before.mean())
    assert torch.equal(adapt(model, x, obj, steps=0, lr=0.01)[0], x)
