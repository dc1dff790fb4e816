"""DexDiffu on small cases: shapes, an overfit of two text-conditioned grasps, determinism,
guidance without text, refinement, checkpoints, and bad input."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.config import DiffusionConfig
from dextog_dist.diffusion.model import ConditionError
from dextog_dist.diffusion.train import CheckpointError, build_model, load_checkpoint, train
from dextog_dist.pose import GraspPose

@pytest.fixture(scope="module")
def trained(tiny, two_grasps, shadow, objects, tmp_path_factory):
    bottle = objects("bottle", 0)
    pose, data = two_grasps(shadow, bottle)
    cfg = DiffusionConfig(**tiny, lr=1e-3, epochs=1500)
    torch.manual_seed(0)
    model = build_model("dexdiffu", shadow, cfg, 16)
    out = tmp_path_factory.mktemp("ckpt")
    stats = train(model, data, cfg, out, kind="dexdiffu", text_encoder="test", progress=False, checkpoint_seconds=1e9)
    return model, pose, data, out, stats, bottle


def test_loss_terms_and_shapes(tiny, two_grasps, shadow, objects):
    bottle = objects("bottle", 0)
    pose, data = two_grasps(shadow, bottle)
    model = build_model("dexdiffu", shadow, DiffusionConfig(**tiny), 16)
    x0, cloud, text = data.batch(model, torch.arange(8), torch.Generator().manual_seed(0))
    assert x0.shape == (8, 9 + 22) and cloud.shape == (8, 128, 3) and text.shape == (8, 16)
    losses = model.loss(x0, cloud, text)
    assert set(losses) == {"loss", "loss_d", "loss_r"} and all(torch.isfinite(v) for v in losses.values())
    # Zero-initialised output layer: the untrained model predicts zero noise, so L_D ~ E[eps^2] = 1.
    assert 0.6 < float(losses["loss_d"].detach()) < 1.4
    no_hand = build_model("dexdiffu", shadow, DiffusionConfig(**{**tiny, "hand_encoder": False}), 16)
    assert no_hand.hand_encoder is None and torch.isfinite(no_hand.loss(x0, cloud, text)["loss"])


def test_overfit_reproduces_each_texts_grasp(trained, shadow):
    model, pose, data, _, stats, _ = trained
    assert stats["loss_d"] < 0.06
    x_true = model.encode_pose(pose)
    for i in range(2):  # the paper's 100-step DDPM sampler
        s = model.sample(data.clouds[0, 0], 8, data.text_emb[i], sampler="ddpm",
                         generator=torch.Generator().manual_seed(i))
        x = model.encode_pose(s)
        d = torch.cdist(x, x_true)
        assert (d.argmin(1) == i).all(), d  # each text gives its own grasp
        assert (s.trans - pose.trans[i]).norm(dim=-1).median() < 0.04, s.trans  # within 4 cm (random poses: ~30 cm)
        assert (s.qpos - pose.qpos[i]).abs().mean() < 0.08  # joints within ~0.08 rad on average


def test_sampling_is_seeded_and_guidance_without_text_is_task_agnostic(trained):
    model, _, data, _, _, _ = trained
    cloud = data.clouds[0, 0]

    def run(seed, **kw):
        return model.sample(cloud, 4, generator=torch.Generator().manual_seed(seed), **kw)

    a, b = run(3, text_emb=data.text_emb[0]), run(3, text_emb=data.text_emb[0])
    assert torch.equal(a.trans, b.trans) and torch.equal(a.qpos, b.qpos)
    assert not torch.equal(a.qpos, run(4, text_emb=data.text_emb[0]).qpos)
    u1, u2 = run(5, text_emb=None, guidance=1.0), run(5, text_emb=None, guidance=4.0)
    assert torch.equal(u1.qpos, u2.qpos)  # no text: the null condition, whatever the weight
    g = run(5, text_emb=data.text_emb[0], guidance=3.0)
    assert torch.isfinite(g.qpos).all() and not torch.equal(g.qpos, run(5, text_emb=data.text_emb[0]).qpos)
    d = run(6, text_emb=data.text_emb[1], sampler="ddpm")
    assert torch.isfinite(d.trans).all() and d.batch_size == torch.Size([4])


def test_checkpoint_round_trips_and_refuses_another_hand(trained, shadow, hand_models):
    model, _, data, out, _, _ = trained
    loaded, meta = load_checkpoint(out, shadow)
    assert meta["kind"] == "dexdiffu" and meta["step"] > 0
    ema_model, _ = load_checkpoint(out, shadow, use_ema=True)
    raw, _ = load_checkpoint(out, shadow, use_ema=False)
    for k, v in model.state_dict().items():
        assert torch.equal(raw.state_dict()[k], v), k
    a = ema_model.sample(data.clouds[0, 0], 2, data.text_emb[0], generator=torch.Generator().manual_seed(0))
    b = loaded.sample(data.clouds[0, 0], 2, data.text_emb[0], generator=torch.Generator().manual_seed(0))
    assert torch.equal(a.qpos, b.qpos)
    with pytest.raises(CheckpointError, match="trained for hand 'shadow'"):
        load_checkpoint(out, hand_models("allegro"))
    with pytest.raises(CheckpointError, match="not a checkpoint"):
        load_checkpoint(out / "nothing", shadow)


def test_resume_continues_the_step_count(trained, shadow, tmp_path):
    import shutil

    model, _, data, out, stats, _ = trained
    shutil.copytree(out, tmp_path / "ck")
    again = build_model("dexdiffu", shadow, model.cfg, 16)
    r = train(again, data, model.cfg, tmp_path / "ck", kind="dexdiffu", text_encoder="test", resume=True,
              progress=False, epochs=model.cfg.epochs + 3)
    assert r["steps"] == stats["steps"] + 3


def test_an_interrupted_save_leaves_the_previous_checkpoint_whole(trained, shadow, tmp_path, monkeypatch):
    """The checkpoint is the set meta.json names: a save that dies before meta.json (a full disk)
    leaves the previous weights, optimizer and meta together."""
    import dataclasses
    import json
    import shutil

    import dextog_dist.diffusion.train as train_mod

    model, _, data, out, stats, _ = trained
    ck = tmp_path / "ck"
    shutil.copytree(out, ck)
    before = json.loads((ck / "meta.json").read_text())
    assert set(before["files"]) == {"model", "optimizer"} and all((ck / f).is_file() for f in before["files"].values())
    real = train_mod.atomic_write_text

    def disk_full(path, text):
        if path.name == "meta.json":
            raise OSError(28, "No space left on device")
        return real(path, text)

    monkeypatch.setattr(train_mod, "atomic_write_text", disk_full)
    again = build_model("dexdiffu", shadow, model.cfg, 16)
    with pytest.raises(OSError, match="No space"):
        train(again, data, model.cfg, ck, kind="dexdiffu", text_encoder="test", resume=True, progress=False,
              epochs=model.cfg.epochs + 2)
    monkeypatch.undo()
    assert json.loads((ck / "meta.json").read_text()) == before
    loaded, meta = load_checkpoint(ck, shadow, use_ema=False)
    for k, v in model.state_dict().items():  # the old weights, as meta.json says
        assert torch.equal(loaded.state_dict()[k], v), k
    # The next save completes the set and removes what meta.json no longer names.
    train(build_model("dexdiffu", shadow, model.cfg, 16), data, model.cfg, ck, kind="dexdiffu", text_encoder="test",
          resume=True, progress=False, epochs=model.cfg.epochs + 1)
    after = json.loads((ck / "meta.json").read_text())
    assert after["step"] == stats["steps"] + 1
    assert sorted(p.name for p in ck.glob("model-*")) == [after["files"]["model"]]
    # --resume keeps the checkpoint's network and kind: another width or kind is refused by name.
    wide = dataclasses.replace(model.cfg, hidden=model.cfg.hidden * 2)
    with pytest.raises(CheckpointError, match="diffusion.hidden"):
        train(build_model("dexdiffu", shadow, wide, 16), data, wide, ck, kind="dexdiffu", text_encoder="test",
              resume=True, progress=False, epochs=model.cfg.epochs + 2)
    with pytest.raises(CheckpointError, match="as cvae"):
        train(build_model("cvae", shadow, model.cfg, 16), data, model.cfg, ck, kind="cvae", text_encoder="test",
              resume=True, progress=False, epochs=model.cfg.epochs + 2)


def test_bad_conditions_fail_clearly(trained):
    model, _, data, _, _, _ = trained
    with pytest.raises(ConditionError, match="empty"):
        model.sample(torch.zeros(0, 3), 2)
    bad = data.clouds[0, 0].clone()
    bad[3, 1] = float("nan")
    with pytest.raises(ConditionError, match="NaN"):
        model.sample(bad, 2)
    with pytest.raises(ConditionError, match="dims"):
        model.sample(data.clouds[0, 0], 2, torch.ones(7))


def test_refinement_lowers_penetration(shadow, objects):
    from dextog_dist.diffusion.refine import refine
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    bottle = objects("bottle", 0)
    # The wrapping grasp pushed 1.2 cm towards the bottle's axis: palm and fingers inside it.
    t = [_WRAP_T[0] - 0.012, _WRAP_T[1], _WRAP_T[2]]
    pose = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([t]), torch.tensor([_WRAP_Q]))
    out, rep = refine(shadow, bottle, pose, steps=60)
    assert rep.pen_before_cm[0] > 0.8
    assert rep.pen_after_cm[0] < 0.5 * rep.pen_before_cm[0]
    assert rep.eta_f_after >= rep.eta_f_before


def test_train_and_generate_commands(two_grasps, shadow, objects, tmp_path):
    """dextog train on a dataset folder, then dextog generate writes a dataset and a picture;
    an unknown task and a missing checkpoint fail with one clear line."""
    from dextog_dist.cli import main
    from dextog_dist.dataset import read_dataset, write_dataset
    from dextog_dist.records import to_columns
    from dextog_dist.records import GraspRecord, Provenance

    bottle = objects("bottle", 0)
    pose, _ = two_grasps(shadow, bottle)
    rec = GraspRecord.create(pose, hand="shadow", object_id=bottle.id, task="lift_and_hold",
                             text=["grasp the bottle", "hold the bottle"], source=Provenance.ANALYTIC)
    ds = write_dataset(tmp_path / "data", shadow, [(bottle, "seen")], {bottle.id: to_columns(rec)}, ["lift_and_hold"])
    small = ["--set", "diffusion.object_points=64", "--set", "diffusion.hand_points=16", "--set", "diffusion.hidden=64",
             "--set", "diffusion.units=1", "--set", "diffusion.batch=2"]
    assert main(["train", str(ds), "--out", str(tmp_path / "ck"), "--epochs", "3", *small]) == 0
    assert (tmp_path / "ck" / "meta.json").is_file() and (tmp_path / "ck" / "train_log.csv").is_file()
    out = tmp_path / "gen"
    assert main(["generate", "--checkpoint", str(tmp_path / "ck"), "--object", "bottle_000", "--text",
                 "lift the bottle", "-n", "3", "--out", str(out), "--set", "diffusion.refine_steps=3",
                 "--set", "diffusion.sample_steps=4"]) == 0
    cols = read_dataset(out).grasps("bottle_000")
    assert len(cols["trans"]) == 3 and (out / "grasps.png").stat().st_size > 1000
    # dextog evaluate: the task-agnostic figures and the cap-twist language figures, with the
    # dataset as the analytic reference.
    import json

    assert main(["evaluate", "--checkpoint", str(tmp_path / "ck"), "--objects", "bottle_000", "-n", "2",
                 "--analytic", str(ds), "--out", str(tmp_path / "eval.json"), "--set", "diffusion.refine_steps=2",
                 "--set", "diffusion.sample_steps=3"]) == 0
    rep = json.loads((tmp_path / "eval.json").read_text())
    assert rep["summary"]["seen"]["grasps"] == 2 and 0 <= rep["summary"]["seen"]["eta_f"] <= 1
    (lang,) = rep["language"]
    assert lang["task"] == "cap_twist" and lang["n_analytic"] == 2 and lang["analytic_ref"] == "object"
    assert all(0 <= lang[k] <= 1 for k in ("rule_pass_train", "rule_pass_heldout", "rule_pass_analytic"))
    # collision-free rule passes are a subset of the rule passes
    assert lang["rule_cf_pass_train"] <= lang["rule_pass_train"] and lang["rule_cf_pass_heldout"] <= lang["rule_pass_heldout"]
    assert rep["summary"]["seen"]["rule_pass_analytic"] == lang["rule_pass_analytic"] and rep["task_refine"] is False
    # An unseen bottle has no analytic grasps: its reference is the pool of the family's (bottle_000's 2).
    assert main(["evaluate", "--checkpoint", str(tmp_path / "ck"), "--objects", "bottle_008", "-n", "2",
                 "--analytic", str(ds), "--out", str(tmp_path / "eval_unseen.json"), "--set", "diffusion.refine_steps=2",
                 "--set", "diffusion.sample_steps=3", "--task-refine"]) == 0
    rep_u = json.loads((tmp_path / "eval_unseen.json").read_text())
    (lang_u,) = rep_u["language"]
    assert rep_u["task_refine"] is True
    assert lang_u["split"] == "unseen" and lang_u["analytic_ref"] == "family" and lang_u["n_analytic"] == 2
    assert lang_u["rule_pass_analytic"] == lang["rule_pass_analytic"]  # the same two grasps, the same rule
    # A pen (held: no table term) beside a bottle in one call: the summary's table depth is the
    # bottle's alone (it once died on the key the pen's row lacks).
    assert main(["eval-model", "--checkpoint", str(tmp_path / "ck"), "--objects", "bottle_000", "pen_000", "-n", "2",
                 "--out", str(tmp_path / "mixed.json"), "--set", "diffusion.refine_steps=2",
                 "--set", "diffusion.sample_steps=3"]) == 0
    mixed = json.loads((tmp_path / "mixed.json").read_text())
    rows = {r["object"]: r for r in mixed["objects"]}
    assert "table_cm_before" in rows["bottle_000"] and "table_cm_before" not in rows["pen_000"]
    assert mixed["summary"]["seen"]["table_cm_before"] == rows["bottle_000"]["table_cm_before"]
    assert mixed["summary"]["seen"]["objects"] == 2
    assert main(["evaluate", "--checkpoint", str(tmp_path / "ck"), "--objects", "bottle_000", "--split", "unseen",
                 "--out", str(tmp_path / "e2.json")]) == 2  # bottle_000 is a seen object
    assert main(["train", str(ds), "--out", str(tmp_path / "x"), "--tasks", "juggle"]) == 2
    assert main(["generate", "--checkpoint", str(tmp_path / "none"), "--object", "bottle_000", "--out",
                 str(tmp_path / "y")]) == 2


def test_epochs_for_small_sets_reach_the_minimum_steps():
    from dextog_dist.diffusion.train import epochs_for

    assert epochs_for(8, 256, 20, 300) == 300  # one step per epoch
    assert epochs_for(1000, 256, 20, 300) == 100  # 3 steps per epoch
    assert epochs_for(100000, 256, 20, 300) == 20  # the epochs already give more steps
    assert epochs_for(8, 256, 20, 0) == 20


def test_ema_warm_up_follows_a_short_run():
    from dextog_dist.diffusion.train import _ema

    net = torch.nn.Linear(3, 1)
    ema = _ema(net, 0.999)
    for k in range(50):  # the weights walk from their start to start + 1
        with torch.no_grad():
            net.weight += 1.0 / 50
        ema.update_parameters(net)
    start = net.weight - 1.0
    lag = (net.weight - ema.module.weight).abs().max()
    assert lag < 0.35 * (net.weight - start).abs().max()  # a flat 0.999 would leave it near the start


@pytest.mark.parametrize("kind", ["dexdiffu", "cvae"])
def test_centred_frame_follows_the_object(tiny, two_grasps, shadow, objects, kind):
    """trans_origin "centre": the network sees the cloud about its bounding-box centre, so an
    object (and its grasp) moved by d gives the same network inputs, and samples for the moved
    cloud are the samples for the original moved by d."""
    bottle = objects("bottle", 0)
    pose, _ = two_grasps(shadow, bottle)
    cloud = bottle.surface_points(0.0, 128, seed=0)[0][0]
    d = torch.tensor([0.3, -0.2, 0.05])
    torch.manual_seed(0)
    model = build_model(kind, shadow, DiffusionConfig(**tiny), 16).eval()
    lo, hi = cloud.amin(0), cloud.amax(0)
    assert torch.allclose(model.frame_origin(cloud[None])[0], (lo + hi) / 2)
    moved = GraspPose(trans=pose.trans + d, rot6d=pose.rot6d, qpos=pose.qpos, batch_size=pose.batch_size)
    x0, c0 = model.training_inputs(pose, cloud.expand(2, -1, -1))
    x1, c1 = model.training_inputs(moved, (cloud + d).expand(2, -1, -1))
    assert torch.allclose(x0, x1, atol=1e-5) and torch.allclose(c0, c1, atol=1e-6)
    assert c0.amax(1).add(c0.amin(1)).abs().max() < 1e-6  # centred clouds
    with torch.no_grad():
        for p in model.parameters():  # a non-trivial output (the noise head starts at zero)
            p.add_(0.05 * torch.randn(p.shape, generator=torch.Generator().manual_seed(p.numel())))
    a = model.sample(cloud, 4, None, steps=3, generator=torch.Generator().manual_seed(1))
    b = model.sample(cloud + d, 4, None, steps=3, generator=torch.Generator().manual_seed(1))
    assert (a.trans - b.trans + d).abs().max() < 1e-4
    assert torch.allclose(a.qpos, b.qpos, atol=1e-4) and torch.allclose(a.rot6d, b.rot6d, atol=1e-4)
    # The translation bound is stated in metres: trans_clip / trans_scale network units.
    cfg = model.cfg
    b = model.x0_bounds(1.2)
    assert torch.allclose(b[:3], torch.full((3,), cfg.trans_clip / cfg.trans_scale))
    assert torch.allclose(b[3:9], torch.full((6,), 1.2 * cfg.rot_scale)) and (b[9:] == 1.2).all()


def test_link_distances_are_the_q1_contact_distances(shadow, objects):
    """Per link, the nearest collision sample's object distance: the same per-link minimum the
    Q1 protocol builds its contacts from (grouped here by primitive, there by point)."""
    from dextog_dist.diffusion.refine import link_distances
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    bottle = objects("bottle", 0)
    pose = GraspPose.from_matrix(torch.tensor([_WRAP_R] * 2), torch.tensor([_WRAP_T, [0.3, 0.0, 0.1]]),
                                 torch.tensor([_WRAP_Q] * 2))
    lp = shadow.link_poses(pose)
    pts = shadow.collision_points(lp)
    d = link_distances(shadow, bottle, pts, bottle.joint_states(0.0, 2), cutoff=1.0)
    full = bottle.signed_distance(pts, 0.0)
    for link in torch.unique(shadow.selfcol_link).tolist():
        sel = shadow.selfcol_link == link
        assert torch.allclose(d[:, link], full[:, sel].amin(-1), atol=1e-6)
    bare = [i for i in range(len(shadow.link_names)) if i not in set(shadow.selfcol_link.tolist())]
    assert torch.isinf(d[:, bare]).all()  # links without collision geometry never count
    assert (d[1, torch.unique(shadow.selfcol_link)] > 0.15).all()  # the far hand touches nothing


def test_contact_energy_shares_one_object_lookup(shadow, objects):
    """With contact keeping, E_pen and E_c read one object lookup at the capture cutoff; the
    energy and its gradient equal those of separate lookups (E_pen's at cutoff 0)."""
    from dextog_dist.diffusion.refine import contact_energy, link_distances, penetration_energy
    from dextog_dist.grasp import energies
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    bottle = objects("bottle", 0)
    g = torch.Generator().manual_seed(2)
    t = torch.tensor([_WRAP_T] * 8) + (torch.rand(8, 3, generator=g) - 0.5) * 0.03
    pose = GraspPose.from_matrix(torch.tensor([_WRAP_R] * 8), t, torch.tensor([_WRAP_Q] * 8))
    pose = GraspPose(trans=pose.trans.requires_grad_(True), rot6d=pose.rot6d, qpos=pose.qpos.requires_grad_(True),
                     batch_size=[8])
    q = bottle.joint_states(0.0, 8)
    pts = bottle.surface_points(0.0, 512, seed=7)[0][0]
    lp = shadow.link_poses(pose)
    hp = shadow.collision_points(lp)
    with torch.no_grad():
        captured = link_distances(shadow, bottle, hp, q, 0.02) < 0.02
    separate = (energies.object_in_hand(shadow.signed_distance(pts, lp))
                + energies.hand_in_object(bottle.signed_distance(hp, q, cutoff=0.0))
                + 10.0 * shadow.self_penetration(lp, hp)
                + 0.3 * contact_energy(link_distances(shadow, bottle, hp, q, 0.02), captured, 0.005))
    merged = penetration_energy(shadow, bottle, pose, pts, q, contact=(captured, 0.02, 0.005), weight_c=0.3)
    assert (energies.hand_in_object(bottle.signed_distance(hp, q, cutoff=0.0)) > 0).sum() >= 2  # some dip in
    torch.testing.assert_close(merged, separate)
    ga = torch.autograd.grad(merged.sum(), [pose.trans, pose.qpos], retain_graph=True)
    gb = torch.autograd.grad(separate.sum(), [pose.trans, pose.qpos])
    for a, b in zip(ga, gb):
        torch.testing.assert_close(a, b)


def test_contact_keeping_pulls_near_links_onto_the_surface(shadow, objects):
    """The wrap grasp shifted 12 mm sideways: a finger dips 3 mm into the bottle and only 7 links
    are within the Q1 contact distance (Q1 = 0). The E_pen descent clears the dip and leaves the
    contacts it lacks; contact keeping also brings the links it starts near to the surface, ends
    as collision-free, and makes a force-closure grasp of it."""
    import dataclasses

    from dextog_dist.diffusion.refine import link_distances, refine
    from dextog_dist.grasp.metrics import grasp_q1
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    bottle = objects("bottle", 0)
    t = [_WRAP_T[0] + 0.012, _WRAP_T[1], _WRAP_T[2]]
    pose = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([t]), torch.tensor([_WRAP_Q]))
    q = bottle.joint_states(0.0, 1)

    def near(p):  # links within the Q1 contact distance (1 cm) of the bottle
        return int((link_distances(shadow, bottle, shadow.collision_points(shadow.link_poses(p)), q, 0.05) < 0.01).sum())

    def q1(p):
        return float(grasp_q1(shadow, shadow.link_poses(p), bottle, 0.0)[0])

    plain, rep_plain = refine(shadow, bottle, pose, DiffusionConfig(refine_contact_steps=0), steps=50)
    cfg = DiffusionConfig(refine_contact_steps=60)
    kept, rep = refine(shadow, bottle, pose, cfg, steps=50)
    assert rep.pen_before_cm[0] > 0.2 and q1(pose) == 0.0
    # The contact steps end on E = 0 over the energy's samples with the links pressed onto the
    # surface (tol 5 mm); the denser depth measurement finds 2 mm there.
    assert rep_plain.pen_after_cm[0] < 0.1 and rep.pen_after_cm[0] < 0.25
    assert near(kept) >= near(plain) + 4
    assert q1(kept) > 0.1 > q1(plain)
    assert rep.grasp_steps > rep_plain.grasp_steps  # the contact steps are paid for
    with pytest.raises(Exception, match="refine_contact_tol_m"):
        dataclasses.replace(cfg, refine_contact_tol_m=0.03)
    with pytest.raises(Exception, match="refine_contact_links"):
        dataclasses.replace(cfg, refine_contact_links="palm")
    with pytest.raises(Exception, match="refine_contact_steps"):
        dataclasses.replace(cfg, refine_contact_steps=-1)
