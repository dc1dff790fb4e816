"""The generation stage: the run's sampling settings, the refinement, the rule and collision masks."""

from __future__ import annotations

import pytest
import torch


class _FixedModel:
    """A stand-in generator that records its sampling keywords and returns given poses (so the
    masks can be checked on known grasps)."""

    def __init__(self, pose, object_points=64):
        from types import SimpleNamespace

        self.pose, self.calls = pose, []
        self.cfg = SimpleNamespace(object_points=object_points)

    def sample(self, cloud, n, emb, **kw):
        self.calls.append({"n": n, "emb": emb, **kw})
        return self.pose[:n].clone()


def _cfg(*sets):
    from dextog_dist.config import load_config

    return load_config(None, list(sets))


def test_generate_samples_with_the_runs_settings_and_masks_rule_and_collisions(thumb_at, shadow, objects):
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.stages import generate

    spray = objects("spray_press", 0)
    top, _ = spray.label_points("button_top_surface", 0.0)
    on = thumb_at(shadow, top[0].mean(0)[None])  # the thumb on the button: passes the rule
    far = on.clone()
    far.trans = far.trans + torch.tensor([0.5, 0.0, 0.0])  # half a metre off: collision-free, fails the rule
    model = _FixedModel(torch.cat([on, far]))
    cfg = _cfg("diffusion.sample_steps=7", "diffusion.sampler=ddim", "diffusion.guidance=1.5")
    enc = TextEncoder.from_config(cfg.text)
    out = generate(model, shadow, spray, cfg, 2, "press the spray button", enc, task="spray_press", refine_steps=0,
                   measure_q1="all")
    kw = model.calls[0]
    assert (kw["steps"], kw["sampler"], kw["guidance"]) == (7, "ddim", 1.5) and kw["emb"] is not None
    assert out.rule_ok.tolist() == [True, False] and out.collision_free[1]
    assert out.keep.tolist() == [bool(out.collision_free[0]), False]
    torch.testing.assert_close(out.pose.trans, out.raw.trans)  # refine_steps=0 leaves the samples
    assert out.q1.shape == (2,) and float(out.q1[1]) == 0.0  # no contact, no closure
    rec = out.records(shadow, spray, "amplified", out.rule_ok)
    assert rec.batch_size == (1,) and list(rec.task) == ["spray_press"] and "pen_cm" in rec.metrics.keys()
    # No text: task-agnostic (no embedding, no rule); a task of another family has no rule here either.
    agnostic = generate(model, shadow, spray, cfg, 2, "", enc, refine_steps=0)
    assert model.calls[-1]["emb"] is None and agnostic.rule_ok is None and agnostic.q1 is None
    assert generate(model, shadow, spray, cfg, 2, "twist", enc, task="cap_twist", refine_steps=0).rule_ok is None
    with pytest.raises(ValueError, match="measure_q1"):
        generate(model, shadow, spray, cfg, 2, "", enc, measure_q1="some")
