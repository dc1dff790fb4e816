"""Test-time collision handling (the paper's E_pen descent): gradient steps on the penetration
energy over the whole pose, wrist and joints.

E = sum of object-point depths inside the hand (hand signed distance at object samples)
  + sum of hand-point depths inside the object (object signed distance at hand samples)
  + w_spen * self-penetration.

Two step rules (``DiffusionConfig.refine_method``):
- "polyak" (default): E is non-negative with a known minimum of 0, so each grasp takes the
  gradient step that reaches E = 0 on the energy's linearisation, dx = -overshoot * E g / |g|^2,
  capped at REFINE_MAX_STEP_M of translation and REFINE_MAX_STEP_RAD of any joint or rotation
  column. The step length follows the depth rather than a fixed rate, so most grasps clear in a
  few steps, and the motion is spread over wrist and joints in proportion to their gradients.
  ``overshoot`` > 1 makes up for the linearisation underestimating a point's depth after others
  have left.
- "adam": Adam at ``refine_lr`` on every coordinate (the first implementation: every coordinate
  moves ~lr per step whatever its depth, so deep grasps need many steps and shallow ones move
  far; kept for comparison).
Measured on 1024 jittered bottle wraps (bench/bench_diffusion.py and a study script): polyak
with overshoot 2 clears every grasp in 6.9k grasp-steps (3.4 s with the before/after
measurement; overshoot 1.5: 7.8k, 1.0: 18k), adam at 2e-3 takes 25k (11 s); after either eta_f is
1.0, and the mean Q1 of the first 128 is 0.054 (polyak) against 0.039 (adam: its hands drift
further, 22 mm on average against 17 mm).

Joints are projected into their limits and the rotation back onto SO(3) after every step. A
grasp whose energy reaches zero is frozen (collision-free: nothing to fix).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dextog_dist.config import DiffusionConfig
from dextog_dist.grasp import energies
from dextog_dist.grasp.metrics import collision_free_rate, penetration_depth_cm
from dextog_dist.grasp.pose import GraspPose, matrix_to_rot6d, rot6d_to_matrix

REFINE_MAX_STEP_M = 0.005  # a Polyak step moves the wrist at most 5 mm ...
REFINE_MAX_STEP_RAD = 0.1  # ... and a joint (or a rotation column entry) at most 0.1 rad


@dataclass
class RefineReport:
    pen_before_cm: torch.Tensor  # B
    pen_after_cm: torch.Tensor  # B
    eta_f_before: float
    eta_f_after: float
    grasp_steps: int = 0  # energy evaluations summed over grasps (the cost)


def penetration_energy(hand, obj, pose: GraspPose, object_points: torch.Tensor, object_q=0.0,
                       w_spen: float = 10.0) -> torch.Tensor:
    lp = hand.link_poses(pose)
    hand_pts = hand.collision_points(lp)
    q = obj._q(object_q, pose.batch_size[0])
    return (energies.object_in_hand(hand.signed_distance(object_points, lp))
            + energies.hand_in_object(obj.signed_distance(hand_pts, q, cutoff=0.0)) + w_spen * hand.self_penetration(lp, hand_pts))


def polyak_step(e: torch.Tensor, grads: list[torch.Tensor], overshoot: float) -> list[torch.Tensor]:
    """Per-grasp steps [d trans B,3, d rot6d B,6, d qpos B,J] towards the zero of the energy's
    linearisation, scaled down together so none exceeds its cap; zero where e <= 0."""
    g2 = sum((g * g).sum(-1) for g in grads).clamp(min=1e-12)
    size = overshoot * e.clamp(min=0) / g2
    d = [-size[:, None] * g for g in grads]
    caps = (REFINE_MAX_STEP_M / d[0].norm(dim=-1).clamp(min=1e-12),
            REFINE_MAX_STEP_RAD / d[1].abs().amax(-1).clamp(min=1e-12),
            REFINE_MAX_STEP_RAD / d[2].abs().amax(-1).clamp(min=1e-12))
    scale = torch.minimum(torch.minimum(caps[0], caps[1]), caps[2]).clamp(max=1.0)
    return [scale[:, None] * v for v in d]


def refine(hand, obj, pose: GraspPose, cfg: DiffusionConfig | None = None, *, steps: int | None = None,
           object_q=0.0, measure: bool = True) -> tuple[GraspPose, RefineReport | None]:
    """Descend E_pen from ``pose`` (metric, object base frame) with ``cfg``'s refinement settings
    (``steps`` overrides cfg.refine_steps); returns the refined poses and penetration / eta_f
    before and after (``measure``)."""
    cfg = cfg or DiffusionConfig()
    steps = cfg.refine_steps if steps is None else steps
    before = penetration_depth_cm(hand, hand.link_poses(pose), obj, object_q) if measure else None
    x = [pose.trans.detach().clone(), pose.rot6d.detach().clone(), pose.qpos.detach().clone()]
    B, cost = pose.batch_size[0], 0
    if steps > 0:
        obj_pts = obj.surface_points(object_q, cfg.refine_object_points, seed=7)[0][0]
        adam = None
        if cfg.refine_method == "adam":
            for v in x:
                v.requires_grad_(True)
            adam = torch.optim.Adam(x, lr=cfg.refine_lr)
        # Active set: a grasp whose energy is zero is collision-free and is frozen where it is;
        # the rest are evaluated each step, so the cost shrinks as grasps clear.
        active = torch.ones(B, dtype=torch.bool)
        for _ in range(steps):
            idx = torch.nonzero(active).squeeze(1)
            if idx.numel() == 0:
                break
            cost += idx.numel()
            if adam is None:
                v = [a[idx].requires_grad_(True) for a in x]
            else:
                v = [a[idx] for a in x]
            p = GraspPose(trans=v[0], rot6d=v[1], qpos=v[2], batch_size=[idx.numel()])
            e = penetration_energy(hand, obj, p, obj_pts, object_q)
            if adam is None:
                grads = torch.autograd.grad(e.sum(), v)
                with torch.no_grad():
                    for a, d in zip(x, polyak_step(e.detach(), list(grads), cfg.refine_overshoot)):
                        a.index_add_(0, idx, d)
            else:
                adam.zero_grad(set_to_none=False)
                e.sum().backward()
                before_step = [a.detach().clone() for a in x]
                adam.step()
            with torch.no_grad():
                active[idx[e.detach() <= 0]] = False
                if adam is not None:  # Adam's momentum moves every row: put the frozen ones back
                    for a, old in zip(x, before_step):
                        a[~active] = old[~active]
                x[1].copy_(matrix_to_rot6d(rot6d_to_matrix(x[1])))
                x[2].copy_(torch.maximum(torch.minimum(x[2], hand.joint_upper), hand.joint_lower))
    pose = GraspPose(trans=x[0].detach(), rot6d=x[1].detach(), qpos=x[2].detach(), batch_size=pose.batch_size)
    if not measure:
        return pose, None
    after = penetration_depth_cm(hand, hand.link_poses(pose), obj, object_q)
    return pose, RefineReport(before, after, collision_free_rate(before), collision_free_rate(after), cost)
