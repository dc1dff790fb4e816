"""Task-agnostic grasp synthesis: a batched annealed optimiser in the style of DexGraspNet.

State per grasp: the pose (trans, rot6d, qpos) and the indices of ``n_contacts`` selected
contact candidates on the hand (the first ones pinned to links by ``contact_slots``: by default
one on the thumb pad, unlike DexGraspNet). Each step:
  1. a gradient step on the total energy, scaled per coordinate by a running RMS of the
     gradient (RMSProp, DexGraspNet's MALA-like update) and by the current temperature;
  2. each selected contact is swapped for a random candidate (of its slot) with probability
     ``switch_prob``;
  3. Metropolis: the new state is kept with probability min(1, exp((E_old - E_new) / T)),
     T = T0 * decay ** (step // period).
Total energy: E_fc + w_dis E_dis + w_pen (object in hand + hand in object) + w_spen E_spen
+ w_joints E_joints (+ w_ground E_ground + w_press E_press when the object stands on a table)
+ w_part E_part (the squeeze's net push on the moving part along its joint; not for task grasps).
Grasps are accepted at the end by thresholds (config ``synthesis.accept_*``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dextog_dist.config import SynthesisConfig
from dextog_dist.grasp import energies
from dextog_dist.grasp.metrics import object_frame_info
from dextog_dist.pose import GraspPose, matrix_to_rot6d, rot6d_to_matrix
from dextog_dist.hand.primitives import depth_inside, inflated
from dextog_dist.tasks import hand_clears_table


@dataclass
class SynthesisResult:
    pose: GraspPose  # B
    contacts: torch.Tensor  # B,n_contacts indices into the hand's contact candidates
    accepted: torch.Tensor  # B bool
    terms: dict[str, torch.Tensor]  # B each, at the final state
    history: list[dict]  # per logged step: step, temperature, energy, acceptance


def _rotation_facing(n: torch.Tensor, palm_normal: torch.Tensor, twist: torch.Tensor) -> torch.Tensor:
    """Rotations R (B,3,3) with R @ palm_normal = -n (the palm faces the surface), twisted about n."""
    target = -torch.nn.functional.normalize(n, dim=-1)
    a = palm_normal.expand_as(target)
    v = torch.cross(a, target, dim=-1)
    c = (a * target).sum(-1, keepdim=True)
    K = torch.zeros(*v.shape[:-1], 3, 3, dtype=v.dtype)
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 0] = -v[..., 2], v[..., 1], v[..., 2]
    K[..., 1, 2], K[..., 2, 0], K[..., 2, 1] = -v[..., 0], -v[..., 1], v[..., 0]
    eye = torch.eye(3, dtype=v.dtype).expand_as(K)
    R_align = eye + K + K @ K / (1 + c[..., None]).clamp(min=1e-6)
    # Twist about the target axis (Rodrigues).
    x, y, z = target.unbind(-1)
    Kt = torch.zeros_like(K)
    Kt[..., 0, 1], Kt[..., 0, 2], Kt[..., 1, 0] = -z, y, z
    Kt[..., 1, 2], Kt[..., 2, 0], Kt[..., 2, 1] = -x, -y, x
    s, co = torch.sin(twist)[..., None, None], torch.cos(twist)[..., None, None]
    R_twist = eye + s * Kt + (1 - co) * (Kt @ Kt)
    return R_twist @ R_align


# Redraws of twists along the long axis: from above, a round leaves about 2 x limit / 180 deg of
# them (0.56 at 50 deg), so 20 rounds leave ~1e-5.
_AXIS_ROUNDS = 20


def principal_axis(points: torch.Tensor) -> torch.Tensor:
    """3: the unit direction of the largest spread of points (P,3): an elongated object's long axis."""
    c = points - points.mean(0)
    return torch.linalg.eigh(c.T @ c / len(points)).eigenvectors[:, -1]


def initial_poses(hand, obj, n: int, cfg: SynthesisConfig, generator: torch.Generator,
                  near: torch.Tensor | None = None) -> GraspPose:
    """Palms facing random surface points of the object from ``init_distance`` away (only
    points within ``task_init_cm`` of ``near``, M,3, when given: a task's part)."""
    surf, normals = obj.surface_points(0.0, 4096, seed=int(torch.randint(1 << 30, (1,), generator=generator)))
    surf, normals = surf[0], normals[0]
    ok = torch.ones(len(surf), dtype=torch.bool)
    if cfg.table:  # no approach from under the table, or a held object's support (pens: from above only)
        up = normals[:, 2] > cfg.init_normal_min_z
        if not up.any():  # e.g. an imported pen without a flat-topped surface: the plain rule
            warnings.warn(f"{obj.id}: no surface point faces up more steeply than synthesis.init_normal_min_z="
                          f"{cfg.init_normal_min_z}; palms start facing any point with normal z > "
                          f"{SynthesisConfig.init_normal_min_z}", stacklevel=2)
            up = normals[:, 2] > SynthesisConfig.init_normal_min_z  # a closed surface has such points
        ok &= up
    if near is not None:
        close = torch.cdist(surf, near.reshape(-1, 3)).min(1).values <= cfg.task_init_cm * 1e-2
        ok = ok & close if (ok & close).any() else close
    idx = torch.nonzero(ok).squeeze(1)
    pick = idx[torch.randint(len(idx), (n,), generator=generator)]
    p, nrm = surf[pick], normals[pick]
    lo, hi = cfg.init_distance
    dist = lo + (hi - lo) * torch.rand(n, 1, generator=generator)
    twist = 2 * np.pi * torch.rand(n, generator=generator)
    ref = hand.reference_pose(1)
    palm_c, palm_n = hand.palm(hand.link_poses(ref))  # in the root frame at the reference pose
    R = _rotation_facing(nrm, palm_n[0], twist)
    if cfg.init_axis_angle_deg > 0:
        # Fingers across the object's long axis: twists whose finger direction lies within
        # init_axis_angle_deg of it are drawn again (a few rounds; the rest keep their last).
        axis = principal_axis(surf)
        lim = float(np.cos(np.deg2rad(cfg.init_axis_angle_deg)))
        for _ in range(_AXIS_ROUNDS):
            bad = ((R @ hand.finger_direction_local) @ axis).abs() > lim
            if not bad.any():
                break
            twist = torch.where(bad, 2 * np.pi * torch.rand(n, generator=generator), twist)
            R = torch.where(bad[:, None, None], _rotation_facing(nrm, palm_n[0], twist), R)
    # Slide the palm back along the fingers' direction so the knuckles, not the palm centre,
    # sit over the sampled point: the fingers then close around the object from there.
    lo_s, hi_s = cfg.init_knuckle_shift
    shift = lo_s + (hi_s - lo_s) * torch.rand(n, 1, generator=generator)
    fingers = R @ hand.finger_direction_local
    target = p + dist * nrm - shift * fingers
    trans = target - (R @ palm_c[0])
    # Joints: a slightly flexed hand with jitter, clamped into the limits.
    lo_q, hi_q = hand.joint_lower, hand.joint_upper
    base = lo_q + cfg.init_flex * (hi_q - lo_q)
    if cfg.init_preshape:  # e.g. the thumb opposed as in the named pose, fingers as above
        pre = hand.named_pose(cfg.init_preshape).qpos[0]
        thumb = torch.tensor([j.startswith(cfg.init_preshape_prefix) for j in hand.joint_names])
        base = torch.where(thumb, pre, base)
    q = base + cfg.init_jitter * (hi_q - lo_q) * (2 * torch.rand(n, hand.num_joints, generator=generator) - 1)
    q = torch.maximum(torch.minimum(q, hi_q), lo_q)
    return GraspPose(trans=trans, rot6d=matrix_to_rot6d(R), qpos=q, batch_size=[n])


OBJECT_POINTS_REF = 512  # the object cloud the energy weights and thresholds were chosen with


class Synthesiser:
    """Holds the per-object constants (object points, torque reference); ``run`` is the loop."""

    def __init__(self, hand, obj, cfg: SynthesisConfig | None = None, task: str | None = None):
        """``task``: a task-oriented task id: task-guided synthesis (hands start at the task's
        part, the soft rule ``grasp.rules.rule_energy`` joins the energy with weight ``w_task``
        and acceptance also requires the rule)."""
        self.hand, self.obj, self.task = hand, obj, task
        self.cfg = (cfg or SynthesisConfig()).for_family(obj.family).for_task(task)
        # The energy's table terms: not for a held object (tasks.Task.support: a pen), which
        # floats as in the paper's synthesis. Its palms still start on the side away from its
        # support (initial_poses; pens from above, which gives far more rule- and lift-passing
        # grasps than any side: docs/experiments/code-rules-tasks.md#e-pen-from-above).
        self.table = self.cfg.table and hand_clears_table(obj.family)
        pts, _ = obj.surface_points(0.0, self.cfg.object_points, seed=1)
        self.object_points = pts[0]
        # The object-in-hand sum counts per OBJECT_POINTS_REF samples, so that its weight and
        # acceptance threshold mean the same depth whatever the cloud's density.
        self.object_points_weight = OBJECT_POINTS_REF / self.cfg.object_points
        # The hand the object-in-hand energy sees: grown by pen_margin_mm (acceptance: the real one).
        self.pen_table = (inflated(hand.prim_table, self.cfg.pen_margin_mm * 1e-3) if self.cfg.pen_margin_mm > 0
                          else hand.prim_table)
        centre, radius = object_frame_info(obj)
        self.centre = torch.tensor(centre, dtype=torch.float32)
        self.radius = radius
        # The contact candidates the optimiser may select (config ``contact_links``; all by
        # default), and per slot where ``contact_slots`` pins the first slots to given links.
        self.candidates = self._candidates(self.cfg.contact_links, "contact_links")
        slots = list(self.cfg.contact_slots)  # no more than n_contacts (SynthesisConfig checks)
        self.slot_candidates = [self._candidates((s,), "contact_slots") for s in slots]
        outside = [s for s, c in zip(slots, self.slot_candidates) if not torch.isin(c, self.candidates).all()]
        if outside:
            raise ValueError(f"synthesis.contact_slots {outside} are not among synthesis.contact_links "
                             f"{list(self.cfg.contact_links)}: add them there or leave the slots empty "
                             f"(synthesis.contact_slots=[])")

    def _candidates(self, names, what: str) -> torch.Tensor:
        """Indices of the hand's contact candidates on the links ``names`` (every one if empty)."""
        hand = self.hand
        allowed = torch.ones(hand.contact_local.shape[0], dtype=torch.bool)
        if names:
            # A finger role (thumb, index, ...) names that finger's distal link on any hand.
            links = [hand.spec.fingers[n].link if n in hand.spec.fingers else n for n in names]
            unknown = sorted(set(links) - set(hand.link_names))
            if unknown:
                raise ValueError(f"synthesis.{what}: {unknown} are neither links nor finger roles "
                                 f"({', '.join(hand.spec.finger_roles)}) of hand {hand.spec.name!r}")
            ids = torch.tensor([hand.link_names.index(n) for n in links])
            allowed = torch.isin(hand.contact_link.cpu(), ids)
            if not allowed.any():
                raise ValueError(f"synthesis.{what} {list(names)} carry no contact candidates")
        return torch.nonzero(allowed).squeeze(1)

    def draw_contacts(self, shape, generator: torch.Generator) -> torch.Tensor:
        """Random contact candidate indices (into the hand's candidates) of shape (B, n_contacts):
        the first slots from their ``contact_slots`` links, the rest from ``contact_links``."""
        idx = self.candidates[torch.randint(len(self.candidates), shape, generator=generator)]
        for k, cand in enumerate(self.slot_candidates):
            idx[:, k] = cand[torch.randint(len(cand), shape[:1], generator=generator)]
        return idx

    def penetration(self, lp, hand_pts: torch.Tensor, table) -> torch.Tensor:
        """B: E_pen, the object samples inside the hand's primitives ``table`` (the real ones or
        the grown ``pen_table``; counted per OBJECT_POINTS_REF samples) plus the hand's
        collision points ``hand_pts`` inside the object."""
        inside = depth_inside(self.object_points, *self.hand.primitive_frames(lp), table)
        return self.object_points_weight * inside + self.obj.depth_inside(hand_pts)

    def energy(self, trans, rot6d, qpos, contact_idx) -> dict[str, torch.Tensor]:
        """All terms (B each) and the weighted total, differentiable in the pose."""
        cfg, hand, obj = self.cfg, self.hand, self.obj
        pose = GraspPose(trans=trans, rot6d=rot6d, qpos=qpos, batch_size=trans.shape[:1])
        lp = hand.link_poses(pose)
        cand, _ = hand.contact_points(lp)
        cp = torch.gather(cand, 1, contact_idx[..., None].expand(-1, -1, 3))
        d_c = obj.signed_distance(cp)
        inward = -obj.outward_normal(cp)  # object normals at the contacts
        hand_pts = hand.collision_points(lp)
        terms = {
            "fc": energies.force_closure(cp, inward, self.centre, cfg.fc_torque_length),
            "dis": energies.contact_distance(d_c),
            # = object_in_hand(hand.signed_distance(...)) + hand_in_object(obj.signed_distance(...)),
            # value and gradient, evaluated on the few points inside only (2-3x faster).
            "pen": self.penetration(lp, hand_pts, self.pen_table),
            "spen": hand.self_penetration(lp, hand_pts),
            "joints": energies.joint_limit_violation(qpos, hand.joint_lower, hand.joint_upper),
        }
        press = self.table and cfg.w_press > 0
        part = cfg.w_part > 0 and self.task is None  # a task's grasp is meant to move its part
        if press or part:  # which pads are near (and on the part) is a selection, not a variable: detached
            tips, pads = hand.fingertips(lp)
            near = (obj.signed_distance(tips.detach()) < cfg.press_near_mm * 1e-3).to(pads.dtype)
        if self.table:
            # The primitives' exact lowest points, not the collision samples: those missed the
            # palm box's corners and the capsules' undersides, and accepted grasps sank up to 1 cm
            # into the table, where the lift test's ground shoved the hand off.
            terms["ground"] = energies.ground_penetration(hand.lowest_z(lp))
            if press:
                terms["press"] = energies.table_press(pads, near)
        if part:
            on = obj.on_moving_part(tips.detach()).to(pads.dtype)
            terms["part"] = energies.part_push(pads, obj.joint_motion(tips.detach()), near * on)
        if self.task is not None:
            from dextog_dist.grasp.rules import rule_energy

            terms["task"] = rule_energy(self.task, hand, obj, lp)
        total = (terms["fc"] + cfg.w_dis * terms["dis"] + cfg.w_pen * terms["pen"] + cfg.w_spen * terms["spen"]
                 + cfg.w_joints * terms["joints"] + cfg.w_ground * terms.get("ground", 0.0)
                 + cfg.w_press * terms.get("press", 0.0) + cfg.w_part * terms.get("part", 0.0)
                 + cfg.w_task * terms.get("task", 0.0))
        terms["total"] = total
        return terms

    def run(self, n: int, seed: int = 0, progress: bool = True, log_every: int = 10) -> SynthesisResult:
        from tqdm import tqdm

        cfg = self.cfg
        g = torch.Generator().manual_seed(seed)
        near = None
        if self.task is not None:
            from dextog_dist.grasp.rules import task_region

            near = task_region(self.task, self.obj)
        pose = initial_poses(self.hand, self.obj, n, cfg, g, near=near)
        x = [pose.trans.clone(), pose.rot6d.clone(), pose.qpos.clone()]
        contacts = self.draw_contacts((n, cfg.n_contacts), g)
        ema = [torch.zeros_like(v) for v in x]
        history = []

        def evaluate(xs, idx):
            xs = [v.detach().requires_grad_(True) for v in xs]
            terms = self.energy(*xs, idx)
            grads = torch.autograd.grad(terms["total"].sum(), xs)
            return {k: v.detach() for k, v in terms.items()}, grads

        terms, grads = evaluate(x, contacts)
        bar = tqdm(range(cfg.steps), desc=f"synthesis {self.obj.id}", unit="step", disable=not progress, leave=False)
        for step in bar:
            T = cfg.temperature * cfg.temperature_decay ** (step // cfg.annealing_period)
            scale = cfg.step_size * T / cfg.temperature
            new_ema = [cfg.rms_decay * e + (1 - cfg.rms_decay) * gr ** 2 for e, gr in zip(ema, grads)]
            new_x = [v - scale * gr / (e.sqrt() + 1e-6) for v, gr, e in zip(x, grads, new_ema)]
            new_x[1] = matrix_to_rot6d(rot6d_to_matrix(new_x[1]))  # stay on the rotation manifold
            # Joints are projected into their limits (E_joints then only measures the rest).
            new_x[2] = torch.maximum(torch.minimum(new_x[2], self.hand.joint_upper), self.hand.joint_lower)
            switch = torch.rand(contacts.shape, generator=g) < cfg.switch_prob
            new_contacts = torch.where(switch, self.draw_contacts(contacts.shape, g), contacts)
            new_terms, new_grads = evaluate(new_x, new_contacts)
            accept = torch.rand(n, generator=g) < torch.exp((terms["total"] - new_terms["total"]) / T).clamp(max=1)
            a = accept[:, None]
            x = [torch.where(a, nv, v) for nv, v in zip(new_x, x)]
            ema = [torch.where(a, ne, e) for ne, e in zip(new_ema, ema)]
            grads = [torch.where(a, ng, gr) for ng, gr in zip(new_grads, grads)]
            contacts = torch.where(a, new_contacts, contacts)
            terms = {k: torch.where(accept, new_terms[k], terms[k]) for k in terms}
            if step % log_every == 0 or step == cfg.steps - 1:
                row = {"step": step, "temperature": T, "acceptance": float(accept.float().mean()),
                       **{f"mean_{k}": float(v.mean()) for k, v in terms.items()}}
                history.append(row)
                bar.set_postfix(E=f"{row['mean_total']:.3f}", acc=f"{row['acceptance']:.2f}")
        pose = GraspPose(trans=x[0], rot6d=x[1], qpos=x[2], batch_size=[n])
        if self.pen_table is not self.hand.prim_table:  # acceptance counts the real hand's penetration
            with torch.no_grad():
                lp = self.hand.link_poses(pose)
                terms["pen"] = self.penetration(lp, self.hand.collision_points(lp), self.hand.prim_table)
        ok = self.accepted(terms)
        if self.task is not None:
            from dextog_dist.grasp.rules import rule_pass

            with torch.no_grad():
                ok &= rule_pass(self.task, self.hand, self.obj, pose)
        return SynthesisResult(pose, contacts, ok, terms, history)

    def accepted(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        cfg = self.cfg
        ok = (terms["fc"] <= cfg.accept_fc) & (terms["dis"] / cfg.n_contacts <= cfg.accept_contact_mm * 1e-3)
        ok &= (terms["pen"] <= cfg.accept_pen_sum_mm * 1e-3) & (terms["spen"] <= cfg.accept_spen_mm * 1e-3)
        ok &= terms["joints"] <= 1e-3
        if "ground" in terms:
            ok &= terms["ground"] <= 1e-3
        return ok


def write_history(history: list[dict], path: Path) -> None:
    """The per-step figures as CSV (for plotting energy and acceptance against the step)."""
    from dextog_dist.io import atomic_write_csv

    atomic_write_csv(path, history)


def optimise_grasps(hand, obj, n: int, cfg: SynthesisConfig, seed: int = 0, progress: bool = True,
                    task: str | None = None):
    """Run the synthesiser in batches of ``cfg.batch`` until n grasps were attempted. Returns
    the accepted poses (None when none was) and the per-step history of every batch."""
    synth = Synthesiser(hand, obj, cfg, task=task)
    kept, history = [], []
    for k, start in enumerate(range(0, n, cfg.batch)):
        size = min(cfg.batch, n - start)
        res = synth.run(size, seed=seed + k, progress=progress)
        history += [{"batch": k, **row} for row in res.history]
        if res.accepted.any():
            kept.append(res.pose[res.accepted])
    return (torch.cat(kept).detach() if kept else None), history
