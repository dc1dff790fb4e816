"""dextog eval-model keeps what it measured: the report is rewritten after every object."""

from __future__ import annotations

import json

import pytest


class _Stand_in:
    def __init__(self, hand, pose):
        from types import SimpleNamespace

        self.hand, self.pose = hand, pose
        self.cfg = SimpleNamespace(object_points=64)

    def sample(self, cloud, n, emb, **kw):
        return self.pose.expand(n).clone()


def test_a_failure_after_the_first_object_leaves_its_figures(shadow, objects, tmp_path, monkeypatch):
    import dextog_dist.stages as stages
    from dextog_dist.config import load_config
    from dextog_dist.evaluation.generator import evaluate_model
    from dextog_dist.grasp.examples import bottle_side_wrap

    real = stages.generate

    def dies_on_the_pen(model, hand, obj, *a, **kw):
        if obj.family == "pen":
            raise RuntimeError("the machine went away")
        return real(model, hand, obj, *a, **kw)

    monkeypatch.setattr(stages, "generate", dies_on_the_pen)
    cfg = load_config(None, ["diffusion.refine_steps=2"])
    out = tmp_path / "eval.json"
    with pytest.raises(RuntimeError, match="went away"):
        evaluate_model(_Stand_in(shadow, bottle_side_wrap(1)), [(objects("bottle", 0), "seen"), (objects("pen", 0), "seen")],
                       cfg, n=2, progress=False, partial=out)
    rep = json.loads(out.read_text())
    assert rep["partial"] is True and [r["object"] for r in rep["objects"]] == ["bottle_000"]
    assert rep["objects"][0]["n"] == 2 and 0 <= rep["objects"][0]["eta_f"] <= 1
    assert [e["task"] for e in rep["language"]] == ["cap_twist"]
