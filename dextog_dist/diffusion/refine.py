"""Test-time collision handling (the paper's E_pen descent): gradient steps on the penetration
energy over the whole pose, wrist and joints.

E = sum of object-point depths inside the hand (hand signed distance at object samples)
  + sum of hand-point depths inside the object (object signed distance at hand samples)
  + w_spen * self-penetration,
minimised with Adam; joints are projected into their limits and the rotation back onto SO(3)
after every step. A grasp whose energy reaches zero is frozen (collision-free: nothing to fix).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dextog_dist.grasp import energies
from dextog_dist.grasp.metrics import collision_free_rate, penetration_depth_cm
from dextog_dist.grasp.pose import GraspPose, matrix_to_rot6d, rot6d_to_matrix


@dataclass
class RefineReport:
    pen_before_cm: torch.Tensor  # B
    pen_after_cm: torch.Tensor  # B
    eta_f_before: float
    eta_f_after: float


def penetration_energy(hand, obj, pose: GraspPose, object_points: torch.Tensor, object_q=0.0,
                       w_spen: float = 10.0) -> torch.Tensor:
    lp = hand.link_poses(pose)
    hand_pts = hand.points_on_links(hand.selfcol_local, hand.selfcol_link, lp)
    q = obj._q(object_q, pose.batch_size[0])
    return (energies.object_in_hand(hand.signed_distance(object_points, lp))
            + energies.hand_in_object(obj.signed_distance(hand_pts, q)) + w_spen * hand.self_penetration(lp))


def refine(hand, obj, pose: GraspPose, steps: int = 200, lr: float = 2e-3, n_object_points: int = 256,
           object_q=0.0, measure: bool = True) -> tuple[GraspPose, RefineReport | None]:
    """Descend E_pen from ``pose`` (metric, object base frame); returns the refined poses and
    penetration / eta_f before and after (``measure``)."""
    before = penetration_depth_cm(hand, hand.link_poses(pose), obj, object_q) if measure else None
    if steps > 0:
        obj_pts, _ = obj.surface_points(object_q, n_object_points, seed=7)
        obj_pts = obj_pts[0]
        x = [pose.trans.detach().clone().requires_grad_(True), pose.rot6d.detach().clone().requires_grad_(True),
             pose.qpos.detach().clone().requires_grad_(True)]
        opt = torch.optim.Adam(x, lr=lr)
        # Active set: a grasp whose energy is zero is collision-free and is frozen where it is
        # (Adam's momentum would otherwise keep moving it); the rest are evaluated each step.
        # With half the samples already free this halves the cost, and it shrinks as grasps clear.
        active = torch.ones(pose.batch_size[0], dtype=torch.bool)
        for _ in range(steps):
            idx = torch.nonzero(active).squeeze(1)
            if idx.numel() == 0:
                break
            p = GraspPose(trans=x[0][idx], rot6d=x[1][idx], qpos=x[2][idx], batch_size=[idx.numel()])
            e = penetration_energy(hand, obj, p, obj_pts, object_q)
            opt.zero_grad(set_to_none=False)
            e.sum().backward()
            before_step = [v.detach().clone() for v in x]
            opt.step()
            with torch.no_grad():
                active[idx[e.detach() <= 0]] = False
                for v, old in zip(x, before_step):
                    v[~active] = old[~active]
                x[1].copy_(matrix_to_rot6d(rot6d_to_matrix(x[1])))
                x[2].copy_(torch.maximum(torch.minimum(x[2], hand.joint_upper), hand.joint_lower))
        pose = GraspPose(trans=x[0].detach(), rot6d=x[1].detach(), qpos=x[2].detach(), batch_size=pose.batch_size)
    if not measure:
        return pose, None
    after = penetration_depth_cm(hand, hand.link_poses(pose), obj, object_q)
    return pose, RefineReport(before, after, collision_free_rate(before), collision_free_rate(after))
