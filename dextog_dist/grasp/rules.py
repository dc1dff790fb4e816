"""The paper's rule-based task filters, as batched torch functions.

Distances are fingertip-point to labelled-surface distances. A labelled surface is a set of
samples with normals; it is read as overlapping discs (surfels) of a radius equal to the
samples' typical spacing, so the distance from a point hovering above a flat label is its true
height, not the distance to the nearest sample (which would add up to half a spacing).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dextog_dist.config import RuleConfig
from dextog_dist.tasks import get_task


@dataclass
class Surface:
    """A labelled surface at the grasps' object states: samples B,M,3, normals B,M,3."""

    points: torch.Tensor
    normals: torch.Tensor
    radius: float  # surfel radius (m)

    @property
    def mean_normal(self) -> torch.Tensor:
        return torch.nn.functional.normalize(self.normals.mean(1), dim=-1)


def surfel_radius(points: torch.Tensor) -> float:
    """Median nearest-neighbour spacing of one sample set (M,3)."""
    d = torch.cdist(points, points)
    d.fill_diagonal_(float("inf"))
    return float(d.min(1).values.median())


def surface_distance(p: torch.Tensor, surf: Surface) -> torch.Tensor:
    """p: B,F,3 -> B,F distance to the union of the surface's discs."""
    v = p[:, :, None] - surf.points[:, None]  # B,F,M,3
    h = (v * surf.normals[:, None]).sum(-1)
    lateral = (v - h[..., None] * surf.normals[:, None]).norm(dim=-1)
    return torch.sqrt(h ** 2 + torch.relu(lateral - surf.radius) ** 2).min(-1).values


def label_surface(obj, name: str, q: torch.Tensor) -> Surface:
    """An object's labelled surface at joint states q (B), read as surfels."""
    pts, nrm = obj.label_points(name, q)
    return Surface(pts, nrm, surfel_radius(obj.labels[name][1]))


def _on(tip, pad, surf: Surface, thr: float) -> torch.Tensor:
    """tip, pad: B,3 -> B: within thr of the surface with the pad facing it (normals opposed)."""
    return (surface_distance(tip[:, None], surf)[:, 0] <= thr) & ((pad * surf.mean_normal).sum(-1) < 0)


def stapler_rule(tips, pads, roles, top: Surface, bottom: Surface, thr: float) -> torch.Tensor:
    """Thumb on the top and index or middle on the bottom, pads opposing; or reversed."""
    th = roles.index("thumb")
    others = [roles.index(r) for r in ("index", "middle") if r in roles]
    forward = _on(tips[:, th], pads[:, th], top, thr) & torch.stack(
        [_on(tips[:, i], pads[:, i], bottom, thr) for i in others]).any(0)
    reverse = _on(tips[:, th], pads[:, th], bottom, thr) & torch.stack(
        [_on(tips[:, i], pads[:, i], top, thr) for i in others]).any(0)
    return forward | reverse


def press_rule(tips, roles, button: Surface, thr: float) -> torch.Tensor:
    """Thumb or index within thr of the button's top surface (spray pressing, pen pressing)."""
    idx = [roles.index(r) for r in ("thumb", "index")]
    return surface_distance(tips[:, idx], button).min(-1).values <= thr


def trigger_rule(tips, pads, roles, trigger: Surface, thr: float) -> torch.Tensor:
    """Index tip within thr of the trigger's outer surface, its pad facing the trigger."""
    i = roles.index("index")
    return _on(tips[:, i], pads[:, i], trigger, thr)


def cap_rule(tips, centre: torch.Tensor, thr: float) -> torch.Tensor:
    """Every fingertip within thr of the cap centre. centre: B,3."""
    return ((tips - centre[:, None]).norm(dim=-1) <= thr).all(-1)


def rule_pass(task_id: str, hand, obj, pose, object_q=0.0, cfg: RuleConfig | None = None) -> torch.Tensor:
    """B bool: which grasps (poses in the object base frame, object at joint state q) pass."""
    cfg = cfg or RuleConfig()
    task = get_task(task_id)
    if not task.task_oriented:
        raise ValueError(f"task {task_id!r} has no rule filter (it is task-agnostic)")
    if obj.family != task.family:
        raise ValueError(f"task {task_id!r} applies to {task.family} objects, not {obj.family} ({obj.id})")
    B = pose.batch_size[0]
    q = obj.joint_states(object_q, B)
    tips, pads = hand.fingertips(hand.link_poses(pose))
    roles = hand.finger_roles

    def surface(name: str) -> Surface:
        return label_surface(obj, name, q)

    mm = 1e-3
    if task_id == "stapler_click":
        return stapler_rule(tips, pads, roles, surface("top_surface"), surface("bottom_surface"), cfg.stapler_mm * mm)
    if task_id == "spray_press":
        return press_rule(tips, roles, surface("button_top_surface"), cfg.spray_press_mm * mm)
    if task_id == "spray_trigger":
        return trigger_rule(tips, pads, roles, surface("trigger_outer_surface"), cfg.trigger_mm * mm)
    if task_id == "cap_twist":
        return cap_rule(tips, obj.label_point("cap_centre", q), cfg.cap_cm * 1e-2)
    if task_id == "pen_press":
        return press_rule(tips, roles, surface("button_top_surface"), cfg.pen_mm * mm)
    raise ValueError(f"no rule written for task {task_id!r}")


def actuating_fingers(task_id: str, hand, obj, pose, object_q=0.0) -> torch.Tensor:
    """B,F bool: the fingertips that perform a task's action from each grasp (the scripted
    verifier presses with them): the nearer of thumb and index to the button (spray and pen
    pressing), the index on a trigger, thumb with index and middle on a stapler. Cap twisting
    turns the wrist and actuates no finger."""
    task = get_task(task_id)
    B = pose.batch_size[0]
    roles = hand.finger_roles
    out = torch.zeros(B, len(roles), dtype=torch.bool)
    if task_id in ("spray_press", "pen_press"):
        surf = label_surface(obj, "button_top_surface", obj.joint_states(object_q, B))
        tips, _ = hand.fingertips(hand.link_poses(pose))
        idx = torch.tensor([roles.index(r) for r in ("thumb", "index")])
        d = surface_distance(tips[:, idx], surf)
        out[torch.arange(B), idx[d.argmin(-1)]] = True
    elif task_id == "spray_trigger":
        out[:, roles.index("index")] = True
    elif task_id == "stapler_click":
        for r in ("thumb", "index", "middle"):
            if r in roles:
                out[:, roles.index(r)] = True
    elif task.task_oriented and task_id != "cap_twist":
        raise ValueError(f"no actuation written for task {task_id!r}")
    return out


CAP_SOFT = 0.8  # the cap rule's soft energy is zero with every fingertip within this share of cap_cm
# The soft rules' facing terms are zero once the pad's cosine to the surface's outward normal is
# at most -FACING (the pad points into it). For the trigger's index pad the guided synthesiser
# left most pads at the bound, and at 0.3 (72 deg off) the closing squeeze mostly slides the
# pad along the trigger instead of pulling it; 0.6 gives more scripted successes
# (docs/experiments/code-rules-tasks.md#e-trigger-facing).
FACING = 0.3
TRIGGER_FACING = 0.6


def rule_energy(task_id: str, hand, obj, lp, object_q=0.0, cfg: RuleConfig | None = None) -> torch.Tensor:
    """B, differentiable in the link poses: a soft version of the task's rule, zero once every
    distance the rule tests is within half its threshold (the cap's: CAP_SOFT of it) and the
    pads face their surfaces (m, plus a facing penalty in units of cosine). The analytic
    synthesiser adds it to grow task seeds (``synthesis.w_task``); ``rule_pass`` still decides."""
    cfg = cfg or RuleConfig()
    task = get_task(task_id)
    if not task.task_oriented or obj.family != task.family:
        raise ValueError(f"task {task_id!r} has no rule for {obj.family} objects")
    B = lp.batch_size[0]
    q = obj.joint_states(object_q, B)
    tips, pads = hand.fingertips(lp)
    roles = hand.finger_roles
    relu = torch.relu

    def surface(name: str) -> Surface:
        return label_surface(obj, name, q)

    def near(finger: str, surf: Surface, thr: float) -> torch.Tensor:
        i = roles.index(finger)
        return relu(surface_distance(tips[:, i:i + 1], surf)[:, 0] - 0.5 * thr)

    def facing(finger: str, surf: Surface, margin: float = FACING) -> torch.Tensor:
        i = roles.index(finger)
        return relu((pads[:, i] * surf.mean_normal).sum(-1) + margin)

    mm = 1e-3
    if task_id in ("spray_press", "pen_press"):
        button = surface("button_top_surface")
        thr = (cfg.spray_press_mm if task_id == "spray_press" else cfg.pen_mm) * mm
        if task_id == "spray_press" or cfg.pen_grip_weight == 0:
            return torch.minimum(near("thumb", button, thr), near("index", button, thr))
        # A pen is held by the pads that do not press: the other of thumb and index, and the
        # middle finger, each on the barrel (within pen_grip_mm) and facing it. Without this
        # term the pinch holds the pen with the pressing pad and one other, and the press pushes
        # it out of the grip (docs/experiments/code-rules-tasks.md#e-pen-hold).
        w = cfg.pen_grip_weight
        hold = {f: _holding(obj, tips[:, roles.index(f)], pads[:, roles.index(f)], q, cfg.pen_grip_mm * mm)
                for f in ("thumb", "index", "middle")}
        return torch.minimum(near("thumb", button, thr) + w * (hold["index"] + hold["middle"]),
                             near("index", button, thr) + w * (hold["thumb"] + hold["middle"]))
    if task_id == "spray_trigger":
        trig = surface("trigger_outer_surface")
        return near("index", trig, cfg.trigger_mm * mm) + 0.01 * facing("index", trig, TRIGGER_FACING)
    if task_id == "stapler_click":
        top, bottom, thr = surface("top_surface"), surface("bottom_surface"), cfg.stapler_mm * mm
        others = [r for r in ("index", "middle") if r in roles]

        def pair(a: Surface, b: Surface) -> torch.Tensor:
            other = torch.stack([near(r, b, thr) + 0.01 * facing(r, b) for r in others]).min(0).values
            return near("thumb", a, thr) + 0.01 * facing("thumb", a) + other

        return torch.minimum(pair(top, bottom), pair(bottom, top))
    if task_id == "cap_twist":
        # Five fingertips (pads ~1 cm across) cannot all sit within half the 2.5 cm radius
        # without overlapping: at 0.5 every guided pose self-penetrates far over the limit
        # (docs/experiments/code-rules-tasks.md#e-cap-soft). CAP_SOFT of it.
        centre = obj.label_point("cap_centre", q)
        return relu((tips - centre[:, None]).norm(dim=-1) - CAP_SOFT * cfg.cap_cm * 1e-2).sum(-1)
    raise ValueError(f"no rule written for task {task_id!r}")


def _holding(obj, tip: torch.Tensor, pad: torch.Tensor, q, tol: float) -> torch.Tensor:
    """B: how far a fingertip (B,3, its pad normal B,3) is from holding the object: its signed
    distance beyond ``tol`` (m), plus 0.01 x how far its pad is from facing the surface (cosine
    to the outward normal at most -FACING; the normal is the distance's gradient, held fixed)."""
    d = obj.signed_distance(tip[:, None], q)[:, 0]
    normal = obj.outward_normal(tip[:, None], q)[:, 0]
    return torch.relu(d - tol) + 0.01 * torch.relu((pad * normal).sum(-1) + FACING)


def task_region(task_id: str, obj) -> torch.Tensor:
    """M,3 points of the object's labelled part a task acts on (at rest): where a task-guided
    synthesiser starts its hands."""
    task = get_task(task_id)
    if task_id == "cap_twist":
        return obj.label_point("cap_centre", 0.0)
    pts = [obj.label_points(name, 0.0)[0][0] for name in task.affordance_parts]
    return torch.cat(pts)
