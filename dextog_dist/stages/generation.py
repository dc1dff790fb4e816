"""The generation stage: DexDiffu (or a baseline generator with the same ``sample``) samples for
one object and one text, with the run's sampling settings, refined by the test-time descent, then
measured against the task's rule and the collision threshold."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from dextog_dist.config import Config
from dextog_dist.pose import GraspPose
from dextog_dist.records import GraspRecord


Q1_MODES = ("none", "kept", "all", "all+raw")


@dataclass
class Generated:
    """n generated grasps of one object. ``raw``: the samples; ``pose``: refined (``raw`` when no
    refinement ran); ``pen_raw_cm`` / ``pen_cm``: penetration before / after; ``rule_ok``: the
    task's rule on ``pose`` (None: no task, or no rule for it on this object's family);
    ``q1`` / ``q1_raw``: Q1 when asked for (``measure_q1``), else None."""

    raw: GraspPose
    pose: GraspPose
    pen_raw_cm: torch.Tensor
    pen_cm: torch.Tensor
    rule_ok: torch.Tensor | None
    text: str
    task: str | None
    q1: torch.Tensor | None = None
    q1_raw: torch.Tensor | None = None
    table_raw_cm: torch.Tensor | None = None  # with diffusion.refine_table: depth under the table
    table_cm: torch.Tensor | None = None

    @property
    def collision_free(self) -> torch.Tensor:
        from dextog_dist.grasp.metrics import COLLISION_FREE_CM

        return self.pen_cm < COLLISION_FREE_CM

    @property
    def keep(self) -> torch.Tensor:
        """Collision-free and (where there is a rule) passing it: the candidates for verification."""
        return self.collision_free if self.rule_ok is None else self.collision_free & self.rule_ok

    def records(self, hand, obj, source: str, mask: torch.Tensor | None = None, model_version: int = -1,
                task: str | None = None) -> GraspRecord:
        """The (masked) grasps as records with their metrics; ``task`` names the task they are for
        where the generation had none (samples drawn task-agnostically, judged for a task)."""
        from dextog_dist.records import TASK_AGNOSTIC

        m = torch.ones(self.pose.batch_size[0], dtype=torch.bool) if mask is None else mask
        rec = GraspRecord.create(self.pose[m], hand=hand.spec.name, object_id=obj.id,
                                 task=task or self.task or TASK_AGNOSTIC, text=self.text, source=source,
                                 model_version=model_version).with_metric("pen_cm", self.pen_cm[m])
        return rec if self.q1 is None else rec.with_metric("q1", self.q1[m])


def _has_rule(task: str | None, obj) -> bool:
    from dextog_dist.tasks import get_task

    if task is None:
        return False
    spec = get_task(task)
    return spec.task_oriented and spec.family == obj.family


def generate(model, hand, obj, cfg: Config, n: int, text: str | None, encoder, *, task: str | None = None,
             seed: int = 0, generator: torch.Generator | None = None, refine_steps: int | None = None,
             task_refine: bool = True, measure_q1: str = "none") -> Generated:
    """n samples of ``model`` on ``obj`` (its cloud drawn with ``seed``) for ``text`` (None or
    empty: task-agnostic), sampled with ``cfg.diffusion.sampling()`` (the run's settings, not the
    checkpoint's), refined with ``cfg.diffusion`` (``refine_steps`` overrides; 0 skips it) and,
    with ``task_refine``, the task's soft rule. ``generator``: the sampling noise (default: seeded
    by ``seed``). ``measure_q1`` (a convex hull per grasp, the costly metric): "none"; "kept" (of
    ``keep``'s grasps, the rest 0); "all"; "all+raw" (the raw samples' too)."""
    from dextog_dist.diffusion.refine import refine
    from dextog_dist.grasp.metrics import grasp_q1
    from dextog_dist.grasp.rules import rule_pass

    if measure_q1 not in Q1_MODES:
        raise ValueError(f"measure_q1 must be one of {Q1_MODES}, got {measure_q1!r}")
    d = cfg.diffusion
    ruled = _has_rule(task, obj)
    g = generator if generator is not None else torch.Generator().manual_seed(seed)
    cloud = obj.surface_points(0.0, model.cfg.object_points, seed=seed)[0][0]
    emb = encoder.encode([text])[0] if text else None
    with torch.no_grad():
        raw = model.sample(cloud, n, emb, generator=g, **d.sampling())
    pose, rep = refine(hand, obj, raw, d, steps=refine_steps, task=task if ruled and task_refine else None,
                       rules=cfg.rules)
    out = Generated(raw=raw, pose=pose, pen_raw_cm=rep.pen_before_cm, pen_cm=rep.pen_after_cm, rule_ok=None,
                    text=text or "", task=task, table_raw_cm=rep.table_before_cm, table_cm=rep.table_after_cm)
    with torch.no_grad():
        if ruled:
            out.rule_ok = rule_pass(task, hand, obj, pose, 0.0, cfg.rules)
        if measure_q1 == "kept":
            m = out.keep
            out.q1 = torch.zeros(n)
            if m.any():
                out.q1[m] = grasp_q1(hand, hand.link_poses(pose[m]), obj, 0.0, penetration_cm=rep.pen_after_cm[m])
        elif measure_q1 != "none":
            out.q1 = grasp_q1(hand, hand.link_poses(pose), obj, 0.0, penetration_cm=rep.pen_after_cm)
        if measure_q1 == "all+raw":
            out.q1_raw = grasp_q1(hand, hand.link_poses(raw), obj, 0.0, penetration_cm=rep.pen_before_cm)
    return out
