"""Q1 on analytic contact sets, penetration depth, eta_f, diversity; the energies."""

from __future__ import annotations

import numpy as np
import torch

from dextog_dist.grasp import energies
from dextog_dist.grasp.metrics import (Q1Config, collision_free_rate, diversity, friction_cone_wrenches,
                                       penetration_depth_cm, q1)

AXES = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])


def _support_min(w: np.ndarray, n_dirs: int = 400_000, seed: int = 0) -> float:
    """An independent estimate of Q1: min over directions u of max_k u.w_k (the support function)."""
    u = np.random.default_rng(seed).normal(size=(n_dirs, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return float((u @ w.T).max(1).min())


def test_symmetric_sphere_grasp_matches_the_hand_computation():
    """Six contacts at +-x, +-y, +-z of a sphere of radius r (torque length r). Normal forces pass
    through the centre, so torques come from friction only: contact e contributes torques in the
    plane orthogonal to e, up to mu in size. The weakest wrench direction is a pure torque along
    u = (1,1,1)/sqrt(3), resisted by mu * sqrt(1 - (u.e)^2) = mu * sqrt(2/3) from every contact
    (the 8-edge cones have a vertex in that direction). So Q1 = mu * sqrt(2/3)."""
    r = 0.05
    pts, normals = AXES * r, -AXES
    for mu in (0.1, 0.3):
        assert abs(q1(pts, normals, np.zeros(3), r, Q1Config(friction=mu)) - mu * np.sqrt(2 / 3)) < 1e-9
    cfg = Q1Config(friction=0.3)
    value = q1(pts, normals, np.zeros(3), r, cfg)
    # An independent bound: the support function sampled over directions never goes below Q1.
    w = friction_cone_wrenches(pts, normals, np.zeros(3), r, cfg.friction, cfg.cone_edges)
    assert value <= _support_min(w) + 1e-9
    # Rotating the whole grasp turns the 8-edge cones about their axes, which can cost up to the
    # octagon's inscribed-circle factor cos(pi/8); and more friction gives a larger Q1.
    R, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))
    rotated = q1(pts @ R.T, normals @ R.T, np.zeros(3), r, cfg)
    assert np.cos(np.pi / 8) * value - 1e-9 <= rotated <= value / np.cos(np.pi / 8) + 1e-9
    assert q1(pts, normals, np.zeros(3), r, Q1Config(friction=0.5)) > value


def test_frictionless_parallel_contacts_give_zero():
    pts = np.array([[0.05, 0, 0], [-0.05, 0, 0]])
    assert q1(pts, -pts / 0.05, np.zeros(3), 0.05, Q1Config(friction=0.0)) == 0.0
    # Two contacts with friction still cannot resist a torque about the line through them.
    assert q1(pts, -pts / 0.05, np.zeros(3), 0.05, Q1Config(friction=0.5)) == 0.0
    # All normals on one side: the origin is outside the hull.
    assert q1(AXES[:1] * 0.05, -AXES[:1].repeat(1, 0), np.zeros(3), 0.05) == 0.0


def test_penetration_gates_q1_and_is_measured(shadow, objects):
    from dextog_dist.grasp.metrics import grasp_q1

    obj = objects("bottle", 0)
    far = shadow.named_pose("open", 2)
    far.trans = torch.tensor([[0.5, 0.0, 0.1], [0.0, 0.0, 0.1]])  # far away; inside the body
    lp = shadow.link_poses(far)
    pen = penetration_depth_cm(shadow, lp, obj, 0.0)
    assert pen[0] == 0.0 and pen[1] > 2.0  # the palm sits deep inside the bottle
    q = grasp_q1(shadow, lp, obj, 0.0, penetration_cm=pen)
    assert q.tolist() == [0.0, 0.0]  # no contact; penetration above 0.5 cm


def test_pushing_the_hand_in_gives_the_expected_depth(shadow, objects):
    """Lower the open hand onto a pen lying on the ground until its lowest collision point is
    d below the top of the barrel: the measured penetration is d."""
    obj = objects("pen", 0)
    prm = obj.parts_doc["params_mm"]
    z_top = (prm["barrel_radius"] + max(prm["barrel_radius"] + prm["grip_extra"], prm["barrel_radius"])) * 1e-3
    # Over the start of the barrel: past the grip, before the clip (which stands higher).
    x0 = -(prm["tip_length"] + prm["grip_length"] + prm["barrel_length"]) / 2 * 1e-3
    barrel_x = x0 + (prm["tip_length"] + prm["grip_length"] + 4) * 1e-3
    pose = shadow.named_pose("open", 4)
    pts = shadow.points_on_links(shadow.selfcol_local, shadow.selfcol_link, shadow.link_poses(pose))
    low = pts[0, pts[0, :, 2].argmin()]
    depth = torch.tensor([-0.01, 0.0, 0.002, 0.004])
    pose.trans = torch.stack([torch.tensor([barrel_x, 0.0, z_top]) - low - torch.tensor([0, 0, float(d)])
                              for d in depth])
    pen = penetration_depth_cm(shadow, shadow.link_poses(pose), obj, 0.0)
    assert pen[0] == 0.0 and pen[1] < 0.05
    np.testing.assert_allclose(pen[2:].numpy(), [0.2, 0.4], atol=0.06)


def test_collision_free_rate_and_diversity():
    assert collision_free_rate(torch.tensor([0.1, 0.4, 0.6, 2.0])) == 0.5
    lo, hi = torch.zeros(3), torch.tensor([1.0, 2.0, 4.0])
    same = diversity(torch.tensor([[0.5, 1.0, 2.0]] * 5), lo, hi)
    assert same["mean_variance"] == 0 and same["mean_range"] == 0
    spread = diversity(torch.tensor([[0.0, 0.0, 0.0], [1.0, 2.0, 4.0]]), lo, hi)
    assert spread["mean_range"] == 1.0 and abs(spread["mean_variance"] - 0.25) < 1e-6


def test_energies_on_analytic_cases():
    # Force closure: balanced opposing normals have zero net wrench; one-sided ones do not.
    pts = torch.tensor([[[0.05, 0, 0], [-0.05, 0, 0]], [[0.05, 0, 0], [0.05, 0.01, 0]]])
    nrm = torch.tensor([[[-1.0, 0, 0], [1, 0, 0]], [[-1.0, 0, 0], [-1, 0, 0]]])
    e = energies.force_closure(pts, nrm)
    assert e[0] < 1e-5 and abs(float(e[1]) - (4 + 0.01 ** 2) ** 0.5) < 1e-4
    torch.testing.assert_close(energies.contact_distance(torch.tensor([[0.01, -0.02]])), torch.tensor([0.03]))
    torch.testing.assert_close(energies.hand_in_object(torch.tensor([[0.01, -0.02, -0.01]])), torch.tensor([0.03]))
    torch.testing.assert_close(energies.object_in_hand(torch.tensor([[0.0, 0.02]])), torch.tensor([0.0]))
    q = torch.tensor([[-0.1, 0.5, 1.2]])
    torch.testing.assert_close(energies.joint_limit_violation(q, torch.zeros(3), torch.ones(3)), torch.tensor([0.3]))
    torch.testing.assert_close(energies.ground_penetration(torch.tensor([[-0.01, 0.2, -0.003]])),
                               torch.tensor([0.013]))
    # Table press: near pads pointing down count their downward part; an opposing pinch across
    # the object (pads horizontal), a pad pointing up and far pads do not; up cancels down.
    s = 0.5 ** 0.5
    pads = torch.tensor([[[0, 0, -1.0], [s, 0, -s], [1, 0, 0]],    # two near pads pointing down
                         [[1.0, 0, 0], [-1, 0, 0], [0, 0, -1]],    # a pinch; the down pad is far
                         [[0, 0, -1.0], [0, 0, 1], [0, 0, -1]]])   # down and up cancel
    near = torch.tensor([[1.0, 1, 1], [1, 1, 0], [1, 1, 0]])
    torch.testing.assert_close(energies.table_press(pads, near), torch.tensor([1 + s, 0.0, 0.0]))
    # Part push: near pads on the part pushing along its motion count, net of the ones pushing
    # against it (those meet the joint's rest limit); a net push against the motion is 0.
    motion = torch.tensor([0, 0, -1.0]).expand(3, 3, 3)  # a button that moves down
    on = torch.tensor([[1.0, 1, 0], [1, 1, 1], [1, 1, 1]])
    torch.testing.assert_close(energies.part_push(pads, motion, near * on), torch.tensor([1 + s, 0.0, 0.0]))
    torch.testing.assert_close(energies.part_push(-pads, motion, near * on), torch.tensor([0.0, 0.0, 0.0]))


def test_force_closure_gradient_balances_the_normals():
    nrm = torch.tensor([[[-1.0, 0.2, 0], [1, 0, 0]]], requires_grad=True)
    pts = torch.tensor([[[0.05, 0, 0], [-0.05, 0, 0]]])
    e0 = energies.force_closure(pts, nrm)
    e0.sum().backward()
    with torch.no_grad():
        e1 = energies.force_closure(pts, nrm - 0.05 * nrm.grad)
    assert e1 < e0
