"""Test-time collision handling (the paper's E_pen descent): gradient steps on the penetration
energy over the whole pose, wrist and joints.

E = sum of object-point depths inside the hand (hand signed distance at object samples)
  + sum of hand-point depths inside the object (object signed distance at hand samples)
  + w_spen * self-penetration.

Two step rules (``DiffusionConfig.refine_method``):
- "polyak" (default): E is non-negative with a known minimum of 0, so each grasp takes the
  gradient step that reaches E = 0 on the energy's linearisation, dx = -overshoot * E M g / g'M g,
  capped at REFINE_MAX_STEP_M of translation and REFINE_MAX_STEP_RAD of any joint or rotation
  column. The step length follows the depth rather than a fixed rate, so most grasps clear in a
  few steps. ``overshoot`` > 1 makes up for the linearisation underestimating a point's depth
  after others have left. M is a diagonal metric over the coordinate groups: a rotation-column
  unit counts as ``refine_lever_rot_m`` metres of wrist translation and a joint radian as
  ``refine_lever_joint_m`` (M = 1 / lever^2). Under the plain gradient (M = I, levers of 1 m)
  E's gradient in a joint is a finger link's length, ~30x smaller than in the translation, so
  the descent moved the wrist alone, backing the hand off instead of opening a finger. Levers
  0.1 / 0.02 m (the defaults) spread the motion over wrist and fingers and raise the refined
  samples' Q1 (docs/experiments/code-diffusion.md#e-refine-levers).
- "adam": Adam at ``refine_lr`` on every coordinate (the first implementation: every coordinate
  moves ~lr per step whatever its depth, so deep grasps need many steps and shallow ones move
  far; kept for comparison). Polyak clears the same grasps in a fraction of the grasp-steps
  (docs/experiments/code-diffusion.md#e-refine-polyak).

Contact keeping (``refine_contact_steps`` > 0 steps before the E_pen descent, 10 by default;
0 = the paper's E_pen alone): those steps add E_c, which pulls every hand link that starts within
``refine_contact_capture_m`` of the object to within ``refine_contact_tol_m`` of its surface,
E_c = sum over those links of relu(d_link - tol), with d_link the object signed distance of the
link's nearest collision sample (the per-link nearest point the Q1 protocol makes its contacts
from). Pushing a sample out of the object alone moves fingers off the surface it had almost
reached, and a link more than 1 cm away is no contact for Q1. The set of links is fixed at the
start, so the energy keeps a zero minimum (collision-free, every captured link touching) and the
Polyak rule applies unchanged; links that start farther away stay where the sample put them
(pulling every link in would change the grasp's type, not repair it). With M = I a grasp
rarely reached that zero, so each one paid all the contact steps; with the levers the fingers
close onto the surface and many grasps reach it and stop early
(docs/experiments/code-diffusion.md#e-contact-steps).

Table (``refine_table``, on by default): the benchmark objects stand on a table at z = 0 of
their base frame, and a sample can put the palm or a finger under it (DexDiffu learns the
training grasps' distribution, not the table). E then also has the depth below z = 0 of every
hand collision primitive's exact lowest point (``hand.primitives.lowest_z``, the synthesis's
ground term), so a refined grasp is out of the table as well; the report gives the deepest
primitive before and after. Off, E is the paper's E_pen, for objects without a support.

Joints are projected into their limits and the rotation back onto SO(3) after every step. A
grasp whose energy reaches zero is frozen (collision-free and, with contact keeping, touching:
nothing to fix), and so is one whose E_pen descent stalls (``refine_patience``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch

from dextog_dist.config import DiffusionConfig
from dextog_dist.grasp import energies
from dextog_dist.grasp.metrics import collision_free_rate, penetration_depth_cm
from dextog_dist.pose import GraspPose, matrix_to_rot6d, rot6d_to_matrix
from dextog_dist.tasks import hand_clears_table

REFINE_MAX_STEP_M = 0.005  # a Polyak step moves the wrist at most 5 mm ...
REFINE_MAX_STEP_RAD = 0.1  # ... and a joint (or a rotation column entry) at most 0.1 rad
REFINE_STALL_DROP = 0.05  # a grasp's energy must fall 5% per cfg.refine_patience steps to go on


@dataclass
class RefineReport:
    pen_before_cm: torch.Tensor  # B
    pen_after_cm: torch.Tensor  # B
    eta_f_before: float
    eta_f_after: float
    grasp_steps: int = 0  # energy evaluations summed over grasps (the cost)
    table_before_cm: torch.Tensor | None = None  # B: deepest hand primitive below z = 0 (cm)
    table_after_cm: torch.Tensor | None = None


def table_depth_cm(hand, link_poses) -> torch.Tensor:
    """B: how far (cm) the lowest hand collision primitive reaches below the table z = 0."""
    return torch.relu(-hand.lowest_z(link_poses).amin(-1)) * 100.0


def link_distances(hand, obj, hand_pts: torch.Tensor, q: torch.Tensor, cutoff: float) -> torch.Tensor:
    """B,L object signed distance (m) of each hand link's nearest collision sample (L = the
    hand's links; a link without collision samples gets +inf). ``cutoff`` as in
    ObjectModel.signed_distance: exact up to it, a constant lower bound beyond."""
    return per_link_min(hand, obj.signed_distance(hand_pts, q, cutoff=cutoff))


def per_link_min(hand, d: torch.Tensor) -> torch.Tensor:
    """B,Q values at the hand's collision samples -> B,L their minimum per link (+inf where a
    link has no samples)."""
    B, K = d.shape[0], len(hand.primitives)
    per_prim = d.view(B, K, -1).amin(-1)  # collision samples are grouped by primitive
    out = per_prim.new_full((B, len(hand.link_names)), float("inf"))
    return out.scatter_reduce(1, hand.prim_link.expand(B, -1), per_prim, reduce="amin", include_self=True)


def contact_energy(link_d: torch.Tensor, captured: torch.Tensor, tol: float) -> torch.Tensor:
    """B,L link distances, B,L bool links to keep in contact -> B: sum of relu(d - tol) (m)."""
    return torch.where(captured, torch.relu(link_d - tol), torch.zeros_like(link_d)).sum(-1)


def penetration_energy(hand, obj, pose: GraspPose, object_points: torch.Tensor, object_q=0.0,
                       w_spen: float = 10.0, contact: tuple[torch.Tensor, float, float] | None = None,
                       weight_c: float = 1.0, table: bool = False, extra=None) -> torch.Tensor:
    """B: E_pen of ``pose`` (metric, object base frame) against ``object_points`` (P,3), plus,
    given ``contact`` = (captured links B,L bool, SDF cutoff m, tol m), weight_c x E_c, plus with
    ``table`` the summed depth of the hand primitives below z = 0 (m, as the other terms), plus
    ``extra(link_poses, object_q)`` when given (the task's soft rule)."""
    lp = hand.link_poses(pose)
    hand_pts = hand.collision_points(lp)
    q = obj.joint_states(object_q, pose.batch_size[0])
    e = hand.depth_inside(object_points, lp) + w_spen * hand.self_penetration(lp, hand_pts)
    if contact is None:  # = energies.hand_in_object(obj.signed_distance(hand_pts, q, cutoff=0.0))
        e = e + obj.depth_inside(hand_pts, q)
    else:
        captured, cutoff, tol = contact
        # Both object terms from one lookup without autograd (exact below the cutoff,
        # ObjectModel.signed_distance); the gradient only flows through the samples inside the
        # object and each primitive's nearest sample (a link's distance is the least of its
        # primitives'), which are looked up again through autograd: the dense lookup's value and
        # gradient without the grid's backward pass over every sample near the object, a
        # sizeable share of the refinement's time
        # (docs/experiments/code-diffusion.md#e-refine-profile).
        with torch.no_grad():
            d = obj.signed_distance(hand_pts, q, cutoff=cutoff)
            B, K = d.shape[0], len(hand.primitives)
            near = d.view(B, K, -1).argmin(-1) + torch.arange(K, device=d.device) * (d.shape[1] // K)  # B,K sample index
        near_pts = torch.gather(hand_pts, 1, near[..., None].expand(-1, -1, 3))
        link_d = per_link_min(hand, obj.signed_distance(near_pts, q, cutoff=cutoff))
        e = e + obj.depth_inside(hand_pts, q, distances=d) + weight_c * contact_energy(link_d, captured, tol)
    if table:
        e = e + energies.ground_penetration(hand.lowest_z(lp))
    if extra is not None:
        e = e + extra(lp, q)
    return e


def polyak_step(e: torch.Tensor, grads: list[torch.Tensor], overshoot: float,
                metric: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> list[torch.Tensor]:
    """Per-grasp steps [d trans B,3, d rot6d B,6, d qpos B,J] towards the zero of the energy's
    linearisation, scaled down together so none exceeds its cap; zero where e <= 0. ``metric``:
    each group's preconditioner m_i; the step is -size * m_i * grad_i with size such that the
    linearised energy drops by overshoot x e."""
    pg = [m * g for m, g in zip(metric, grads)]
    g2 = sum((g * p).sum(-1) for g, p in zip(grads, pg)).clamp(min=1e-12)
    size = overshoot * e.clamp(min=0) / g2
    d = [-size[:, None] * p for p in pg]
    caps = (REFINE_MAX_STEP_M / d[0].norm(dim=-1).clamp(min=1e-12),
            REFINE_MAX_STEP_RAD / d[1].abs().amax(-1).clamp(min=1e-12),
            REFINE_MAX_STEP_RAD / d[2].abs().amax(-1).clamp(min=1e-12))
    scale = torch.minimum(torch.minimum(caps[0], caps[1]), caps[2]).clamp(max=1.0)
    return [scale[:, None] * v for v in d]


def _descend(hand, obj, x: list[torch.Tensor], steps: int, cfg: DiffusionConfig, obj_pts: torch.Tensor,
             q: torch.Tensor, contact: tuple[torch.Tensor, float, float] | None, weight_c: float,
             active: torch.Tensor | None = None, extra=None) -> int:
    """``steps`` descent steps on the rows of x = [trans, rot6d, qpos] (updated in place);
    returns the grasp-steps spent. Active set (``active``, B bool, updated in place; all rows
    when None): a grasp whose energy is zero (collision-free, and touching with ``contact``) is
    frozen where it is; the rest are evaluated each step, so the cost shrinks as grasps clear."""
    B, cost = x[0].shape[0], 0
    adam = None
    if cfg.refine_method == "adam":
        for v in x:
            v.requires_grad_(True)
        adam = torch.optim.Adam(x, lr=cfg.refine_lr)
    metric = (1.0, cfg.refine_lever_rot_m ** -2, cfg.refine_lever_joint_m ** -2)
    active = torch.ones(B, dtype=torch.bool) if active is None else active
    # Stall check of the E_pen descent (cfg.refine_patience steps, 0 = off): every grasp's
    # energy must drop below (1 - REFINE_STALL_DROP) x its value at the window's start within
    # the window, or it is frozen. A few grasps per batch never clear (a finger wedged between
    # features); at a handful of rows a step costs ~5 ms of fixed overhead, and they kept the
    # descent going to its last step. Not in the contact steps: a grasp frozen there would skip
    # the E_pen descent while still penetrating, and their slow progress is their gain
    # (docs/experiments/code-diffusion.md#e-refine-patience).
    patience = cfg.refine_patience if contact is None else 0
    ref = torch.full((B,), float("inf"))
    for t in range(steps):
        idx = torch.nonzero(active).squeeze(1)
        if idx.numel() == 0:
            break
        cost += idx.numel()
        v = [a[idx] for a in x] if adam is not None else [a[idx].requires_grad_(True) for a in x]
        p = GraspPose(trans=v[0], rot6d=v[1], qpos=v[2], batch_size=[idx.numel()])
        c = None if contact is None else (contact[0][idx], contact[1], contact[2])
        e = penetration_energy(hand, obj, p, obj_pts, q[idx], contact=c, weight_c=weight_c, table=cfg.refine_table,
                               extra=extra)
        if adam is None:
            grads = torch.autograd.grad(e.sum(), v)
            with torch.no_grad():
                for a, d in zip(x, polyak_step(e.detach(), list(grads), cfg.refine_overshoot, metric)):
                    a.index_add_(0, idx, d)
        else:
            adam.zero_grad(set_to_none=False)
            e.sum().backward()
            before_step = [a.detach().clone() for a in x]
            adam.step()
        with torch.no_grad():
            ed = e.detach()
            active[idx[ed <= 0]] = False
            if patience and t % patience == 0:
                if t:  # the window ends: freeze the grasps whose energy did not drop enough
                    active[idx[ed > (1 - REFINE_STALL_DROP) * ref[idx]]] = False
                ref[idx] = ed
            if adam is not None:  # Adam's momentum moves every row: put the frozen ones back
                for a, old in zip(x, before_step):
                    a[~active] = old[~active]
            x[1].copy_(matrix_to_rot6d(rot6d_to_matrix(x[1])))
            x[2].copy_(torch.maximum(torch.minimum(x[2], hand.joint_upper), hand.joint_lower))
    for a in x:
        a.requires_grad_(False)
    return cost


def refine(hand, obj, pose: GraspPose, cfg: DiffusionConfig | None = None, *, steps: int | None = None,
           object_q=0.0, measure: bool = True, task: str | None = None,
           rules=None) -> tuple[GraspPose, RefineReport | None]:
    """Descend E_pen from ``pose`` (metric, object base frame) with ``cfg``'s refinement settings
    (``steps`` overrides cfg.refine_steps): first cfg.refine_contact_steps steps with contact
    keeping (when its weight is positive), then ``steps`` of E_pen alone (with the table term
    under cfg.refine_table), which leaves the grasps as collision-free as the paper's descent
    does. With ``task`` (a task-oriented task of the object's family) both phases also descend
    cfg.refine_task_weight x the task's soft rule (``grasp.rules.rule_energy`` under ``rules``, a
    RuleConfig), so the repair keeps the fingers where the task needs them. Returns the refined
    poses and penetration / eta_f before and after (``measure``), and the table depth before and
    after with cfg.refine_table."""
    cfg = cfg or DiffusionConfig()
    if cfg.refine_table and not hand_clears_table(obj.family):  # a held object (a pen) has no table
        cfg = dataclasses.replace(cfg, refine_table=False)
    steps = cfg.refine_steps if steps is None else steps
    lp0 = hand.link_poses(pose) if measure else None
    before = penetration_depth_cm(hand, lp0, obj, object_q) if measure else None
    x = [pose.trans.detach().clone(), pose.rot6d.detach().clone(), pose.qpos.detach().clone()]
    B, cost = pose.batch_size[0], 0
    contact_steps = cfg.refine_contact_steps if cfg.refine_contact_weight > 0 and steps > 0 else 0
    if steps > 0:
        obj_pts = obj.surface_points(object_q, cfg.refine_object_points, seed=7)[0][0]
        q = obj.joint_states(object_q, B)
        active = torch.ones(B, dtype=torch.bool)
        extra = None
        if task is not None and cfg.refine_task_weight > 0:
            from dextog_dist.grasp.rules import rule_energy

            w = cfg.refine_task_weight
            extra = lambda lp, q_rows: w * rule_energy(task, hand, obj, lp, q_rows, rules)  # noqa: E731
        if contact_steps:
            with torch.no_grad():
                cut = cfg.refine_contact_capture_m
                captured = link_distances(hand, obj, hand.collision_points(hand.link_poses(pose)), q, cut) < cut
                if cfg.refine_contact_links == "tips":
                    captured &= torch.isin(torch.arange(captured.shape[1]), hand.tip_link)
            # A grasp the contact steps bring to E = 0 has E_pen = 0 as well (every term is >= 0):
            # the E_pen descent starts from the others (the contact steps freeze no other).
            cost += _descend(hand, obj, x, contact_steps, cfg, obj_pts, q, (captured, cut, cfg.refine_contact_tol_m),
                             cfg.refine_contact_weight, active, extra)
        cost += _descend(hand, obj, x, steps, cfg, obj_pts, q, None, 0.0, active, extra)
    pose = GraspPose(trans=x[0].detach(), rot6d=x[1].detach(), qpos=x[2].detach(), batch_size=pose.batch_size)
    if not measure:
        return pose, None
    lp = hand.link_poses(pose)
    after = penetration_depth_cm(hand, lp, obj, object_q)
    rep = RefineReport(before, after, collision_free_rate(before), collision_free_rate(after), cost)
    if cfg.refine_table:
        rep.table_before_cm, rep.table_after_cm = table_depth_cm(hand, lp0), table_depth_cm(hand, lp)
    return pose, rep
