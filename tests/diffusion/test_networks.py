"""The encoders' fast paths against their plain definitions, and precision and step-rule
options of sampling and refinement."""

from __future__ import annotations

import json

import pytest
import torch

from dextog_dist.config import ConfigError, DiffusionConfig
from dextog_dist.diffusion import networks
from dextog_dist.diffusion.networks import PointNet


def _plain(net: PointNet, x: torch.Tensor) -> torch.Tensor:
    """The textbook PointNet: the activation after every per-point layer, then the max pool."""
    h = x
    for m in net.mlp:
        h = m(h)
    if net.activation == "relu":
        h = torch.relu(h)
    return net.head(h.amax(-2))


@pytest.mark.parametrize("activation", ["relu", "silu"])
def test_pointnet_pools_before_the_last_relu_and_chunks_without_changing_the_result(activation, monkeypatch):
    torch.manual_seed(0)
    net = PointNet(4, 32, activation=activation)
    x = torch.randn(37, 50, 4)
    ref = _plain(net, x)
    monkeypatch.setattr(networks, "_POINT_CHUNK", 200)  # 4 clouds a chunk: 10 chunks, the last partial
    torch.testing.assert_close(net(x), ref)
    # Gradients flow through the chunks as through the single pass.
    xa, xb = x.clone().requires_grad_(True), x.clone().requires_grad_(True)
    (ga,) = torch.autograd.grad(net(xa).sum(), xa)
    (gb,) = torch.autograd.grad(_plain(net, xb).sum(), xb)
    torch.testing.assert_close(ga, gb)
    with pytest.raises(ValueError, match="activation"):
        PointNet(4, 32, activation="tanh")


def test_checkpoint_without_point_activation_loads_as_silu(shadow, tmp_path):
    """A checkpoint written before diffusion.point_activation and trans_origin existed trained
    SiLU encoders in the object's base frame."""
    from dextog_dist.diffusion.train import _ema, build_model, load_checkpoint, save_checkpoint

    cfg = DiffusionConfig(object_points=32, hand_points=16, hidden=32, units=1, point_feature=16,
                          text_feature=16, time_feature=16, point_activation="silu")
    model = build_model("dexdiffu", shadow, cfg, 8)
    save_checkpoint(tmp_path, model, _ema(model, 0.9), torch.optim.Adam(model.parameters()),
                    {"kind": "dexdiffu", "hand": "shadow", "text_encoder": "test", "text_dim": 8,
                     "config": cfg.__dict__, "epoch": 0, "step": 1})
    meta = json.loads((tmp_path / "meta.json").read_text())
    del meta["config"]["point_activation"], meta["config"]["trans_origin"], meta["config"]["rot_scale"]
    (tmp_path / "meta.json").write_text(json.dumps(meta))
    loaded, _ = load_checkpoint(tmp_path, shadow, use_ema=False)
    assert loaded.cfg.point_activation == "silu" and loaded.hand_encoder.activation == "silu"
    assert loaded.cfg.trans_origin == "base" and loaded.cfg.rot_scale == 1.0
    assert (loaded.frame_origin(torch.rand(2, 10, 3) + 1) == 0).all()
    x = torch.randn(3, 16, 4)
    torch.testing.assert_close(loaded.hand_encoder(x), model.hand_encoder(x))


def test_bf16_sampling_stays_near_fp32(shadow, objects):
    """The same seed through a random-weight model in both precisions: bf16 rounding moves the
    samples by much less than the spread between seeds."""
    from dextog_dist.diffusion.model import DexDiffu, sample_bf16

    assert sample_bf16("fp32", torch.device("cpu")) is False and sample_bf16("bf16", torch.device("cpu")) is True
    torch.manual_seed(0)
    cfg = DiffusionConfig(object_points=64, hand_points=32, hidden=64, units=2, point_feature=32,
                          text_feature=32, time_feature=16, sample_precision="fp32")
    model = DexDiffu(shadow, cfg, 8).eval()
    for p in model.denoiser.out.parameters():  # the zero-initialised output layer: give it weights
        torch.nn.init.normal_(p, std=0.05)
    cloud = objects("bottle", 0).surface_points(0.0, 64, seed=0)[0][0]
    text = torch.nn.functional.normalize(torch.ones(8), dim=0)

    def draw(precision, seed):
        model.cfg.sample_precision = precision
        return model.encode_pose(model.sample(cloud, 16, text, steps=5, generator=torch.Generator().manual_seed(seed)))

    a, b, other = draw("fp32", 1), draw("bf16", 1), draw("fp32", 2)
    assert (a - b).abs().mean() < 0.1 * (a - other).abs().mean()
    with pytest.raises(ConfigError, match="sample_precision"):
        DiffusionConfig(sample_precision="fp16")
    with pytest.raises(ConfigError, match="trans_origin"):
        DiffusionConfig(trans_origin="center")
    with pytest.raises(ConfigError, match="trans_clip"):
        DiffusionConfig(trans_clip=0.0)


def test_polyak_step_reaches_the_linearised_zero_and_respects_its_caps():
    from dextog_dist.diffusion.refine import REFINE_MAX_STEP_M, polyak_step

    # E = 3 mm of depth with gradient -1 along x in translation only: the step is 3 mm times the
    # overshoot along +x; a 2 cm depth is capped at the translation limit; E = 0 does not move.
    g = [torch.tensor([[-1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0]]), torch.zeros(3, 6), torch.zeros(3, 22)]
    d = polyak_step(torch.tensor([0.003, 0.02, 0.0]), g, overshoot=1.5)
    torch.testing.assert_close(d[0][0], torch.tensor([0.0045, 0, 0]))
    torch.testing.assert_close(d[0][1], torch.tensor([REFINE_MAX_STEP_M, 0, 0]))
    assert d[0][2].abs().sum() == 0 and d[1].abs().sum() == 0 and d[2].abs().sum() == 0


def test_polyak_metric_preconditions_each_group_and_keeps_the_linearised_drop():
    from dextog_dist.diffusion.refine import polyak_step

    # E = 1 mm, gradient 1 in x and 0.02 (a 2 cm lever) in one joint. Plain: the joint moves
    # 0.02 / 1.0004 of the wrist's step (no real motion); with the joint's metric 1 / 0.02^2
    # the two drop E equally, and either way the linearised drop is overshoot x E.
    g = [torch.tensor([[1.0, 0, 0]]), torch.zeros(1, 6), torch.zeros(1, 22)]
    g[2][0, 3] = 0.02
    e = torch.tensor([0.001])
    for metric in [(1.0, 1.0, 1.0), (1.0, 100.0, 0.02 ** -2)]:
        d = polyak_step(e, g, overshoot=2.0, metric=metric)
        drop = sum((a * b).sum() for a, b in zip(g, d))
        torch.testing.assert_close(drop, torch.tensor(-0.002))
        ratio = float(d[2][0, 3] / d[0][0, 0])
        assert ratio == pytest.approx(0.02 * metric[2])
    torch.testing.assert_close(g[0][0, 0] * d[0][0, 0], g[2][0, 3] * d[2][0, 3])


def test_refinement_with_lever_metric_moves_fingers_not_the_wrist(shadow, objects):
    """The wrap with its fingers curled 0.15 rad further into the bottle (1.2 cm deep): under
    the plain gradient (levers of 1 m) the descent backs the whole hand off (2.6 cm) and the
    joints stay; with the default levers the fingers open by about the curl and the wrist moves
    a few mm."""
    import dataclasses

    from dextog_dist.diffusion.refine import refine
    from dextog_dist.pose import GraspPose
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    bottle = objects("bottle", 0)
    q = torch.tensor([_WRAP_Q]) + 0.15 * (torch.tensor([_WRAP_Q]).abs() > 0.1)
    q = torch.maximum(torch.minimum(q, shadow.joint_upper), shadow.joint_lower)
    pose = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), q)
    lever = DiffusionConfig()
    plain = dataclasses.replace(lever, refine_lever_rot_m=1.0, refine_lever_joint_m=1.0)
    moved = {}
    for name, cfg in (("lever", lever), ("plain", plain)):
        out, rep = refine(shadow, bottle, pose, cfg)
        assert rep.pen_before_cm[0] > 1.0 and rep.pen_after_cm[0] < 0.2, name
        moved[name] = (float((out.trans - pose.trans).norm()), float((out.qpos - pose.qpos).abs().max()))
    assert moved["plain"][0] > 0.015 and moved["lever"][0] < 0.3 * moved["plain"][0]
    assert 0.08 < moved["lever"][1] < 0.25 and moved["lever"][1] > 10 * moved["plain"][1]
    with pytest.raises(ConfigError, match="refine_lever"):
        DiffusionConfig(refine_lever_joint_m=0.0)


def test_refinement_energy_equals_the_dense_lookup_in_value_and_gradient(shadow, objects):
    """penetration_energy looks the object up without autograd and again through it only at the
    samples that carry a gradient; against the formula over every sample (hand-in-object depth
    of the dense lookup, per-link minimum of all samples) on wraps pushed in and pulled out."""
    from dextog_dist.diffusion.refine import contact_energy, penetration_energy, per_link_min
    from dextog_dist.grasp import energies
    from dextog_dist.pose import GraspPose
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    bottle = objects("bottle", 0)
    g = torch.Generator().manual_seed(3)
    n = 12
    t = torch.tensor([_WRAP_T]) + 0.015 * (2 * torch.rand(n, 3, generator=g) - 1)
    q = torch.tensor([_WRAP_Q]) + 0.2 * (2 * torch.rand(n, len(_WRAP_Q), generator=g) - 1)
    q = torch.maximum(torch.minimum(q, shadow.joint_upper), shadow.joint_lower)
    pose = GraspPose.from_matrix(torch.tensor([_WRAP_R] * n), t, q)
    pts = bottle.surface_points(0.0, 256, seed=7)[0][0]
    captured = torch.rand(n, len(shadow.link_names), generator=g) < 0.7
    cut, tol = 0.02, 0.005

    def grads(fn):
        v = [pose.trans.clone().requires_grad_(), pose.rot6d.clone().requires_grad_(), pose.qpos.clone().requires_grad_()]
        e = fn(GraspPose(trans=v[0], rot6d=v[1], qpos=v[2], batch_size=[n]))
        return e.detach(), torch.autograd.grad(e.sum(), v)

    def dense(p, contact):
        lp = shadow.link_poses(p)
        hp = shadow.collision_points(lp)
        d = bottle.signed_distance(hp, bottle.joint_states(0.0, n), cutoff=cut if contact else 0.0)
        e = shadow.depth_inside(pts, lp) + energies.hand_in_object(d) + 10.0 * shadow.self_penetration(lp, hp)
        e = e + energies.ground_penetration(shadow.lowest_z(lp))
        return e + 0.3 * contact_energy(per_link_min(shadow, d), captured, tol) if contact else e

    for contact in (True, False):
        c = (captured, cut, tol) if contact else None
        e_new, g_new = grads(lambda p: penetration_energy(shadow, bottle, p, pts, contact=c, weight_c=0.3, table=True))
        e_old, g_old = grads(lambda p: dense(p, contact))
        assert (e_old > 1e-3).sum() >= n // 2, "most of the jittered wraps penetrate"
        torch.testing.assert_close(e_new, e_old, rtol=1e-5, atol=1e-7)
        for a, b in zip(g_new, g_old):
            torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("method", ["polyak", "adam"])
def test_both_refinement_rules_clear_a_pushed_in_wrap(shadow, objects, method):
    from dextog_dist.diffusion.refine import refine
    from dextog_dist.pose import GraspPose
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    bottle = objects("bottle", 0)
    t = [_WRAP_T[0] - 0.012, _WRAP_T[1], _WRAP_T[2]]  # 1.2 cm into the bottle
    pose = GraspPose.from_matrix(torch.tensor([_WRAP_R] * 2), torch.tensor([t, _WRAP_T]), torch.tensor([_WRAP_Q] * 2))
    out, rep = refine(shadow, bottle, pose, DiffusionConfig(refine_method=method, refine_steps=150))
    assert rep.pen_before_cm[0] > 0.8 and rep.pen_after_cm[0] < 0.3
    assert rep.grasp_steps > 0
    # The hand cleared by about the depth, not by backing far away from the bottle: the wrist
    # moved under 4 cm, and the wrist and fingers together by at least a few mm (with the lever
    # metric the fingers open part of the way instead of the wrist taking all of it).
    wrist = float((out.trans[0] - pose.trans[0]).norm())
    fingers = float((out.qpos[0] - pose.qpos[0]).abs().max())
    assert wrist < 0.04 and (wrist > 0.005 or fingers > 0.05)
    with pytest.raises(ConfigError, match="refine_method"):
        DiffusionConfig(refine_method="lbfgs")


def test_a_grasp_whose_energy_stalls_is_frozen_after_the_patience_window(shadow, objects, monkeypatch):
    """Two grasps: the pushed-in wrap, and a hand far from the bottle given a constant extra
    energy of 1 (no gradient, so it can never improve). With patience 20 the stuck one is
    frozen at step 20 of the E_pen descent instead of running all 200 steps, and the wrap ends
    exactly as without."""
    import dextog_dist.diffusion.refine as R
    from dextog_dist.pose import GraspPose
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    plain_energy = R.penetration_energy

    def stuck_far_hand(hand, obj, pose, *a, **k):
        return plain_energy(hand, obj, pose, *a, **k) + (pose.trans[:, 0] > 0.2).float()

    monkeypatch.setattr(R, "penetration_energy", stuck_far_hand)
    bottle = objects("bottle", 0)
    t = [_WRAP_T[0] - 0.012, _WRAP_T[1], _WRAP_T[2]]
    pose = GraspPose.from_matrix(torch.tensor([_WRAP_R] * 2), torch.tensor([t, [0.3, 0.0, 0.1]]),
                                 torch.tensor([_WRAP_Q] * 2))
    runs = {}
    for patience in (0, 20):
        cfg = DiffusionConfig(refine_patience=patience, refine_contact_steps=0)
        runs[patience] = R.refine(shadow, bottle, pose, cfg, measure=False)[0], R.refine(shadow, bottle, pose, cfg)[1]
    (out0, rep0), (out20, rep20) = runs[0], runs[20]
    assert rep0.grasp_steps > 200 and rep20.grasp_steps <= 21 + (rep0.grasp_steps - 200)
    torch.testing.assert_close(out20.trans, out0.trans)
    torch.testing.assert_close(out20.qpos, out0.qpos)
    assert rep20.pen_after_cm[0] < 0.3
    # The contact steps freeze no stalled grasp (one frozen there would skip the E_pen descent):
    # the stuck hand pays all 30 of them, then is frozen 20 steps into the E_pen descent.
    far = GraspPose(trans=pose.trans[1:], rot6d=pose.rot6d[1:], qpos=pose.qpos[1:], batch_size=[1])
    _, rep = R.refine(shadow, bottle, far, DiffusionConfig(refine_patience=20, refine_contact_steps=30))
    assert rep.grasp_steps == 30 + 21
    with pytest.raises(ConfigError, match="refine_patience"):
        DiffusionConfig(refine_patience=-1)


def test_task_refinement_keeps_a_cap_grasp_on_the_cap(shadow, objects):
    """A real cap-twist grasp with its fingers curled 0.1 rad into the cap (0.6 cm deep): the
    plain repair opens them off the cap and the rule fails; with the task's soft rule in the
    energy the repair clears the penetration and the fingertips stay on the cap."""
    from dextog_dist.diffusion.refine import refine
    from dextog_dist.grasp import rules
    from dextog_dist.pose import GraspPose
    from dextog_dist.grasp.examples import CAP_TWIST_Q as _CAP_Q, CAP_TWIST_R as _CAP_R, CAP_TWIST_T as _CAP_T

    bottle = objects("bottle", 0)
    q = torch.tensor([_CAP_Q]) + 0.1 * (torch.tensor([_CAP_Q]).abs() > 0.1)
    q = torch.maximum(torch.minimum(q, shadow.joint_upper), shadow.joint_lower)
    pose = GraspPose.from_matrix(torch.tensor([_CAP_R]), torch.tensor([_CAP_T]), q)
    assert rules.rule_pass("cap_twist", shadow, bottle, pose)[0]
    plain, rep_plain = refine(shadow, bottle, pose, DiffusionConfig())
    kept, rep = refine(shadow, bottle, pose, DiffusionConfig(), task="cap_twist")
    assert rep.pen_before_cm[0] > 0.5 and rep_plain.pen_after_cm[0] < 0.25 and rep.pen_after_cm[0] < 0.25
    assert not rules.rule_pass("cap_twist", shadow, bottle, plain)[0]
    assert rules.rule_pass("cap_twist", shadow, bottle, kept)[0]
    off, _ = refine(shadow, bottle, pose, DiffusionConfig(refine_task_weight=0.0), task="cap_twist")
    torch.testing.assert_close(off.qpos, plain.qpos)  # weight 0 is the plain repair
    with pytest.raises(ValueError, match="no rule"):
        refine(shadow, bottle, pose, DiffusionConfig(), task="spray_press")
    with pytest.raises(ConfigError, match="refine_task_weight"):
        DiffusionConfig(refine_task_weight=-1.0)


def test_refinement_lifts_a_hand_out_of_the_table_only_when_asked(shadow, objects):
    """A hand 1 cm under the table z = 0 and far from the object: with refine_table the descent
    raises it until its lowest primitive is on the table (and no further than the steps' cap
    allows past it); without, the paper's E_pen is already zero and nothing moves."""
    from dextog_dist.diffusion.refine import refine, table_depth_cm
    from dextog_dist.pose import GraspPose

    bottle = objects("bottle", 0)
    pose = GraspPose.from_matrix(torch.eye(3)[None], torch.tensor([[0.3, 0.0, 0.0]]), shadow.joint_lower[None].clamp(min=0))
    low = float(shadow.lowest_z(shadow.link_poses(pose)).min())
    pose = GraspPose(trans=pose.trans - torch.tensor([0.0, 0.0, low + 0.01]), rot6d=pose.rot6d, qpos=pose.qpos,
                     batch_size=[1])
    torch.testing.assert_close(table_depth_cm(shadow, shadow.link_poses(pose)), torch.tensor([1.0]))
    out, rep = refine(shadow, bottle, pose, DiffusionConfig(refine_steps=50))
    assert rep.table_before_cm[0] > 0.99 and rep.table_after_cm[0] < 0.02
    assert float(rep.pen_after_cm[0]) == 0.0
    rise = float(out.trans[0, 2] - pose.trans[0, 2])
    assert 0.0095 < rise < 0.025  # out by about the depth (the Polyak overshoot is at most 2x)
    out, rep = refine(shadow, bottle, pose, DiffusionConfig(refine_steps=50, refine_table=False))
    assert rep.table_before_cm is None
    torch.testing.assert_close(out.trans, pose.trans)
    # A pen starts held (tasks.Task.support): no table under it, so refine_table leaves it alone.
    out, rep = refine(shadow, objects("pen", 0), pose, DiffusionConfig(refine_steps=50))
    assert rep.table_before_cm is None
    torch.testing.assert_close(out.trans, pose.trans)
