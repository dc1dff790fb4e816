"""The loop's roles in-process (no Ray): each calls its stage and answers in columns."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch


def _cfg(*sets):
    from dextog_dist.config import load_config

    return load_config("configs/debug.yaml", list(sets))


def test_roles_find_imported_objects_by_their_id(tmp_path):
    from dextog_dist.loop.roles import ObjectCache
    from dextog_dist.objects.export import generated_object

    src = tmp_path / "my_pen"
    shutil.copytree(generated_object("pen", 3), src)
    parts = json.loads((src / "parts.json").read_text())
    parts["id"] = "my_pen"
    (src / "parts.json").write_text(json.dumps(parts))
    objects = ObjectCache([str(src)])
    assert objects("my_pen").id == "my_pen" and objects("my_pen").family == "pen"
    assert objects("bottle_000").id == "bottle_000"  # generated ids still resolve


def test_sampler_role_samples_with_the_runs_sampling_settings(monkeypatch):
    """A --set of a sampling field reaches the loop's sampler (it once reached only dextog generate)."""
    from dextog_dist.loop.roles import SamplerRole

    seen = []
    outputs = {}
    for steps in (2, 5):
        role = SamplerRole(_cfg(f"diffusion.sample_steps={steps}", "diffusion.sampler=ddim"), text_dim=384)
        role.model.load_state_dict(SamplerRole(_cfg(), text_dim=384).model.state_dict())  # the same weights
        real = role.model.sample

        def spy(*a, _real=real, **kw):
            seen.append(kw.get("steps"))
            out = _real(*a, **kw)
            outputs.setdefault(kw.get("steps"), out)
            return out

        monkeypatch.setattr(role.model, "sample", spy)
        cols, stats = role.generate("bottle_000", "cap_twist", 4, seed=1)
        assert stats["sampled"] == 4 and stats["kept"] == (len(cols["trans"]) if cols else 0)
    assert seen == [2, 5]
    assert not torch.allclose(outputs[2].trans, outputs[5].trans)  # and it changes what the sampler draws


def test_sampler_role_keeps_only_rule_passing_collision_free_grasps(monkeypatch):
    from dextog_dist.loop.roles import SamplerRole
    from dextog_dist.records import Columns

    # A rule nothing can pass: the sampler must return no candidate, whatever it drew.
    role = SamplerRole(_cfg("rules.cap_cm=0.0001"), text_dim=384)
    cols, stats = role.generate("bottle_000", "cap_twist", 4, seed=0)
    assert cols == {} and stats["kept"] == 0
    # The debug rule (every grasp passes): what comes back is collision-free and unverified.
    role = SamplerRole(_cfg("diffusion.refine_steps=40"), text_dim=384)
    cols, stats = role.generate("bottle_000", "cap_twist", 8, seed=0)
    if cols:
        assert (cols[Columns.PEN_CM] < 0.5).all() and (cols[Columns.SUCCESS] == -1).all()
        assert set(cols[Columns.SOURCE]) == {"amplified"} and set(cols[Columns.TASK]) == {"cap_twist"}


def _wrap_and_open_hand():
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T
    from dextog_dist.pose import GraspPose
    from dextog_dist.records import GraspRecord, Provenance, to_columns

    wrap = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    beside = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([[_WRAP_T[0] + 0.03, _WRAP_T[1], _WRAP_T[2]]]),
                                   torch.zeros(1, 22))
    rec = GraspRecord.create(torch.cat([wrap, beside]), hand="shadow", object_id="bottle_000", task="lift_and_hold",
                             text="pick up the bottle", source=Provenance.ANALYTIC)
    return to_columns(rec)


def test_verifier_role_labels_by_the_published_policy_beside_the_scripted_column(tmp_path):
    """The policy learner publishes the task's policy (a fresh residual one: about the scripted
    controller), the verifier labels with it over the run's labelling starts and runs the script
    on the same starts: the wrap holds, the open hand beside the bottle does not."""
    pytest.importorskip("mani_skill")
    from dextog_dist.loop.roles import PolicyLearnerRole, VerifierRole
    from dextog_dist.records import Columns as C

    cols = _wrap_and_open_hand()
    cfg = _cfg("loop.tasks=[lift_and_hold]", "verify.starts=2")
    learner = PolicyLearnerRole(cfg, tmp_path / "policies")
    p = learner.fit("lift_and_hold", {"bottle_000": cols}, frames=0, round_=0)
    assert p["version"] == 0 and p["trained"] == 0 and (tmp_path / "policies" / "lift_and_hold" / "policy.json").is_file()
    verifier = VerifierRole(cfg)
    with pytest.raises(RuntimeError, match="no policy of 'lift_and_hold'"):
        verifier.verify("bottle_000", "lift_and_hold", cols)
    out = verifier.verify("bottle_000", "lift_and_hold", cols, policy=p)  # the call carries the published policy
    assert verifier.policies["lift_and_hold"][0] == 0
    assert out[C.SUCCESS].dtype == np.int8 and out[C.SUCCESS].tolist() == [1, 0]
    assert out[C.SHARE].tolist() == [1.0, 0.0] and out["scripted_share"].tolist() == [1.0, 0.0]
    assert out[C.START_SEED].tolist() == [0, 0] and out[C.POLICY].tolist() == [0, 0]
    assert len(verifier.envs._envs) == 1  # the script and a policy of the same physics share one env, kept
    scripted = VerifierRole(_cfg("loop.tasks=[lift_and_hold]", "verify.starts=1", "loop.verifier=scripted", "seed=3"))
    out = scripted.verify("bottle_000", "lift_and_hold", cols)
    assert out[C.SUCCESS].tolist() == [1, 0] and out[C.POLICY].tolist() == [C.SCRIPTED] * 2
    assert out[C.START_SEED].tolist() == [3, 3]  # the run's seed offsets its labelling starts


def test_synthesis_and_learner_roles_feed_the_sampler(tmp_path):
    from dextog_dist.loop.roles import LearnerRole, SamplerRole, SynthesisRole
    from dextog_dist.records import Columns

    cols, counts = SynthesisRole(_cfg()).synthesize("bottle_000", 8, seed=0)
    assert counts["attempted"] == 8 and counts["lifted"] == -1  # the debug preset skips the lift test
    assert set(cols) == set(Columns.ALL) and set(cols[Columns.SOURCE]) == {"analytic"}
    learner = LearnerRole(_cfg(), text_dim=384, out=tmp_path / "ckpt")
    version, weights, stats = learner.fit({"bottle_000": cols}, epochs=1, seed=0)
    assert version >= 1 and stats["grasps"] == len(cols[Columns.TRANS]) and (tmp_path / "ckpt" / "meta.json").is_file()
    sampler = SamplerRole(_cfg(), text_dim=384)
    assert sampler.set_weights((version, weights)) == version
    assert sampler.set_weights((version - 1, weights)) == version  # an older version is ignored
    restarted = SamplerRole(_cfg(), text_dim=384)  # as Ray restarts it: no weights until a call brings them
    restarted.generate("bottle_000", "cap_twist", 2, seed=0, weights=(version, weights))
    assert restarted.version == version
    v2, _, _ = LearnerRole(_cfg(), text_dim=384, out=tmp_path / "ckpt").fit({"bottle_000": cols}, epochs=1)
    assert v2 > version  # a restarted learner continues from its checkpoint's version
