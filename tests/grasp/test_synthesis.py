"""The analytic synthesiser: it lowers the energy, its acceptance obeys the thresholds, and the
command writes a dataset."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from dextog_dist.config import ConfigError, SynthesisConfig
from dextog_dist.grasp.synthesis import Synthesiser, initial_poses


def test_initial_palms_face_the_object(shadow, objects):
    obj = objects("bottle", 0)
    pose = initial_poses(shadow, obj, 16, SynthesisConfig(), torch.Generator().manual_seed(0))
    centre, normal = shadow.palm(shadow.link_poses(pose))
    d = obj.signed_distance(centre[None])[0]
    assert ((d > 0.015) & (d < 0.07)).all()  # 2-6 cm from the surface (the grid adds a little)
    surf = centre + d[:, None] * normal  # stepping along the palm normal reaches the object
    assert obj.signed_distance(surf[None])[0].abs().max() < 0.012


def test_optimiser_lowers_the_energy(shadow, objects):
    obj = objects("spray_press", 0)
    synth = Synthesiser(shadow, obj, SynthesisConfig(batch=8, steps=60))
    res = synth.run(8, seed=1, progress=False, log_every=1)
    first, last = res.history[0]["mean_total"], res.history[-1]["mean_total"]
    assert last < 0.5 * first
    # The final terms are those of the final state (recomputed independently).
    again = synth.energy(res.pose.trans, res.pose.rot6d, res.pose.qpos, res.contacts)
    torch.testing.assert_close(again["total"], res.terms["total"], rtol=1e-4, atol=1e-4)


def test_object_in_hand_term_does_not_scale_with_the_cloud(shadow, objects):
    """The object-in-hand sum counts per 512 samples: a cloud 8x as dense estimates the same
    depth integral (weights and thresholds keep their meaning), where a bare sum would be 8x."""
    obj = objects("bottle", 0)
    pose = initial_poses(shadow, obj, 16, SynthesisConfig(), torch.Generator().manual_seed(0))
    centre, normal = shadow.palm(shadow.link_poses(pose))
    d = obj.signed_distance(centre[None])[0]
    pose.trans = pose.trans + (d + 0.015)[:, None] * normal  # the palm 1.5 cm into the bottle
    lp = shadow.link_poses(pose)
    sums = []
    for n in (512, 4096):
        synth = Synthesiser(shadow, obj, SynthesisConfig(object_points=n))
        sums.append(synth.object_points_weight * shadow.depth_inside(synth.object_points, lp))
    assert (sums[0] > 0).all()
    assert abs(float(sums[1].mean() / sums[0].mean()) - 1) < 0.15


def test_pen_margin_counts_near_points_and_acceptance_reads_the_real_hand(shadow, objects):
    """With pen_margin_mm the energy also counts object points near the hand; the final terms
    (what acceptance reads) hold the penetration of the real hand at the final pose."""
    obj = objects("spray_press", 0)
    synth = Synthesiser(shadow, obj, SynthesisConfig(batch=8, steps=20, pen_margin_mm=2.0))
    res = synth.run(8, seed=1, progress=False)
    pose = res.pose
    grown = synth.energy(pose.trans, pose.rot6d, pose.qpos, res.contacts)["pen"]
    lp = shadow.link_poses(pose)
    real = shadow.depth_inside(synth.object_points, lp) + obj.depth_inside(shadow.collision_points(lp))
    torch.testing.assert_close(res.terms["pen"], real, rtol=1e-5, atol=1e-7)
    assert (grown >= real - 1e-7).all() and (grown > real).any()
    assert synth.object_points_weight == 1.0  # 512 samples: no reweighting in this comparison


def test_ground_term_reads_the_primitives_lowest_points_not_the_samples(shadow, objects):
    """A tilted open hand set with its lowest collision sample 0.5 mm above the table still has
    a primitive corner or cap below it: the ground term is that exact depth (a term on the
    samples missed the palm box's corners and let accepted grasps sink up to 1 cm into the table;
    docs/experiments/code-config-synthesis.md#e-ground-term)."""
    from dextog_dist.pose import matrix_to_rot6d

    pose = shadow.named_pose("open", 8)
    q, _ = torch.linalg.qr(torch.randn(8, 3, 3, generator=torch.Generator().manual_seed(0)))
    pose.rot6d = matrix_to_rot6d(q * torch.linalg.det(q)[:, None, None])
    pose.trans = torch.zeros(8, 3)
    lp = shadow.link_poses(pose)
    pose.trans[:, 2] = 5e-4 - shadow.collision_points(lp)[..., 2].min(-1).values  # samples 0.5 mm up
    lp = shadow.link_poses(pose)
    assert torch.allclose(shadow.collision_points(lp)[..., 2].min(-1).values, torch.tensor(5e-4), atol=1e-6)
    depth = torch.relu(-shadow.lowest_z(lp)).sum(-1)
    assert (depth > 2e-3).any()  # the samples alone would have seen no penetration at all
    s = Synthesiser(shadow, objects("stapler", 0), SynthesisConfig())
    contacts = s.draw_contacts((8, s.cfg.n_contacts), torch.Generator().manual_seed(0))
    terms = s.energy(pose.trans, pose.rot6d, pose.qpos, contacts)
    torch.testing.assert_close(terms["ground"], depth)
    assert not s.accepted(terms)[depth > 1e-3].any()
    # A pen starts held (tasks.Task.support): it floats, no ground or press term, though its
    # palms still start from above (initial_poses reads the config's table).
    s = Synthesiser(shadow, objects("pen", 0), SynthesisConfig())
    terms = s.energy(pose.trans, pose.rot6d, pose.qpos, s.draw_contacts((8, 3), torch.Generator().manual_seed(0)))
    assert "ground" not in terms and "press" not in terms and s.cfg.table


def test_press_term_counts_the_near_fingertip_pads_pointing_down(shadow, objects):
    """E_press on two analytic poses of bottle_000: an open hand palm-down over the cap (two
    fingertips 5 mm above it, pads pointing straight down, the others 2+ cm away) gives 2; the
    side wrap (pads facing the bottle's side) little; the total carries w_press x E_press, and
    the term is absent at weight 0 or without the table."""
    from dextog_dist.grasp.examples import bottle_side_wrap, palm_down_over_top

    bottle = objects("bottle", 0)
    over = palm_down_over_top(shadow, bottle, 0.005, fingers=(1, 2, 3, 4))
    pads = shadow.fingertips(shadow.link_poses(over))[1]
    assert torch.allclose(pads[0, 1:, 2], torch.tensor(-1.0))  # the open fingers' pads point down
    pose = torch.cat([over, bottle_side_wrap()])
    d = bottle.signed_distance(shadow.fingertips(shadow.link_poses(pose))[0])
    assert ((d[0] < 0.01) == torch.tensor([False, False, True, True, False])).all()  # middle and ring

    def terms(**kw):
        s = Synthesiser(shadow, bottle, SynthesisConfig(**kw))
        return s.energy(pose.trans, pose.rot6d, pose.qpos, s.draw_contacts((2, 4), torch.Generator().manual_seed(0)))

    on, off = terms(w_press=1.0), terms(w_press=0.0)
    assert on["press"][0] == pytest.approx(2.0, abs=1e-4) and on["press"][1] < 0.5
    torch.testing.assert_close(on["total"] - off["total"], on["press"])
    assert "press" not in off and "press" not in terms(w_press=1.0, table=False)


def test_part_term_counts_the_near_pads_pushing_the_part_along_its_joint(shadow, objects):
    """E_part over spray_press_000's head (which moves down): an open hand palm-down 5 mm above
    it has its pads pointing straight down, so every near pad on the head counts 1; the total
    carries w_part x E_part; the term is absent at weight 0 and in task-guided synthesis (a
    task's grasp is meant to move the part)."""
    from dextog_dist.grasp.examples import palm_down_over_top

    press = objects("spray_press", 0)
    over = palm_down_over_top(shadow, press, 0.005, fingers=(1, 2))
    tips, pads = shadow.fingertips(shadow.link_poses(over))
    assert torch.allclose(pads[0, 1:, 2], torch.tensor(-1.0))
    on_head = (press.signed_distance(tips) < 0.01) & press.on_moving_part(tips)
    assert on_head.sum() >= 1

    def terms(task=None, **kw):
        s = Synthesiser(shadow, press, SynthesisConfig(**kw), task=task)
        return s.energy(over.trans, over.rot6d, over.qpos, s.draw_contacts((1, 4), torch.Generator().manual_seed(0)))

    on, off = terms(w_part=1.0), terms(w_part=0.0)
    assert on["part"][0] == pytest.approx(float(on_head.sum()), abs=1e-4)
    torch.testing.assert_close(on["total"] - off["total"], on["part"])
    assert "part" not in off and "part" not in terms(task="spray_press", w_part=1.0)


def test_acceptance_follows_the_thresholds(shadow, objects):
    synth = Synthesiser(shadow, objects("pen", 0), SynthesisConfig(accept_fc=0.5, accept_contact_mm=5))
    ok = {"fc": torch.tensor([0.4, 0.6, 0.4, 0.4]), "dis": torch.tensor([0.01, 0.01, 0.03, 0.01]),
          "pen": torch.tensor([0.0, 0.0, 0.0, 0.006]), "spen": torch.zeros(4), "joints": torch.zeros(4),
          "ground": torch.zeros(4)}
    assert synth.accepted(ok).tolist() == [True, False, False, False]


def test_synthesize_command_writes_a_dataset(tmp_path: Path):
    from dextog_dist.cli import main
    from dextog_dist.dataset import read_dataset

    out = tmp_path / "analytic"
    # Loose thresholds so that a few dozen steps accept something: this tests the plumbing.
    assert main(["synthesize", "--objects", "pen_000", "-n", "6", "--out", str(out), "--set", "synthesis.steps=20",
                 "--set", "synthesis.batch=6", "--set", "synthesis.accept_fc=100", "--set",
                 "synthesis.accept_contact_mm=1000", "--set", "synthesis.accept_pen_sum_mm=1000", "--set",
                 "synthesis.accept_spen_mm=1000", "--set", "synthesis.lift_filter=false"]) == 0
    ds = read_dataset(out)
    cols = ds.grasps("pen_000")
    assert len(cols["trans"]) >= 1 and set(cols["source"]) == {"analytic"} and set(cols["kind"]) == {"task_agnostic"}
    assert (out / "logs" / "pen_000_synthesis.csv").read_text().startswith("batch,step,temperature")
    assert not any(map(lambda v: v != v, cols["pen_cm"]))  # measured


def test_synthesize_command_with_a_task_writes_rule_records(tmp_path: Path, capsys):
    from dextog_dist.cli import main
    from dextog_dist.dataset import read_dataset

    out = tmp_path / "guided"
    loose = ["--set", "synthesis.steps=20", "--set", "synthesis.batch=6", "--set", "synthesis.accept_fc=100",
             "--set", "synthesis.accept_contact_mm=1000", "--set", "synthesis.accept_pen_sum_mm=1000",
             "--set", "synthesis.accept_spen_mm=1000", "--set", "synthesis.lift_filter=false"]
    assert main(["synthesize", "--objects", "spray_press_000", "-n", "6", "--task", "spray_press", "--out", str(out),
                 *loose]) == 0
    # 20 steps rarely pass the rule: this checks the plumbing (the library test above checks
    # that guided grasps pass it).
    ds = read_dataset(out)
    assert ds.manifest["tasks"] == ["spray_press"] and [o["id"] for o in ds.objects] == ["spray_press_000"]
    # A task of another family is refused before any work, with one line naming both.
    assert main(["synthesize", "--objects", "bottle_000", "-n", "2", "--task", "spray_press", "--out",
                 str(tmp_path / "x")]) == 2
    assert "spray_press" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_task_guided_synthesis_grows_rule_passing_grasps(shadow, objects):
    """With the soft rule and hands started at the button, far more grasps pass the spray-press
    rule than without (the unguided planner's are task-agnostic); accepted ones pass it."""
    from dextog_dist.grasp.rules import rule_pass

    obj = objects("spray_press", 0)
    cfg = SynthesisConfig(batch=16, steps=300, annealing_period=4, accept_fc=100, accept_contact_mm=1000,
                          accept_pen_sum_mm=1000, accept_spen_mm=1000)
    plain = Synthesiser(shadow, obj, cfg).run(16, seed=3, progress=False)
    guided = Synthesiser(shadow, obj, cfg, task="spray_press").run(16, seed=3, progress=False)
    p_plain = rule_pass("spray_press", shadow, obj, plain.pose).float().mean()
    p_guided = rule_pass("spray_press", shadow, obj, guided.pose).float().mean()
    assert p_guided >= 0.25 and p_guided > p_plain + 0.2
    assert "task" in guided.terms and "task" not in plain.terms
    assert rule_pass("spray_press", shadow, obj, guided.pose[guided.accepted]).all()
    # A task's weight overrides (synthesis.task_weights) reach its guided synthesiser only.
    bottle = objects("bottle", 0)
    assert Synthesiser(shadow, bottle, cfg, task="cap_twist").cfg.w_spen == cfg.task_weights["cap_twist"]["w_spen"]
    assert Synthesiser(shadow, bottle, cfg).cfg.w_spen == cfg.w_spen
    # A family's settings (synthesis.family_settings) reach its objects' synthesisers only.
    fam = dataclasses.replace(cfg, family_settings={"bottle": {"w_spen": 7.0}})
    assert Synthesiser(shadow, bottle, fam).cfg.w_spen == 7.0 and Synthesiser(shadow, obj, fam).cfg.w_spen == cfg.w_spen


def test_contact_links_restrict_the_selected_contacts(shadow, objects):
    import pytest

    links = ("thdistal", "ffdistal", "mfdistal")
    cfg = SynthesisConfig(batch=4, steps=20, n_contacts=3, contact_links=links, switch_prob=0.5)
    res = Synthesiser(shadow, objects("pen", 0), cfg).run(4, seed=0, progress=False)
    on = {shadow.link_names[int(k)] for k in shadow.contact_link[res.contacts.reshape(-1)]}
    assert on and on <= set(links)
    with pytest.raises(ValueError, match="'nolink'.* neither links nor finger roles"):
        Synthesiser(shadow, objects("pen", 0), SynthesisConfig(contact_links=("nolink",)))


def test_contact_slots_pin_the_first_contacts_to_their_links_through_every_resampling(shadow, objects):
    # Slot 0 on the thumb pad (a finger role), slot 1 on the palm (a link); the rest anywhere.
    cfg = SynthesisConfig(batch=8, steps=30, n_contacts=4, contact_slots=("thumb", "palm"), switch_prob=1.0)
    synth = Synthesiser(shadow, objects("bottle", 0), cfg)
    res = synth.run(8, seed=0, progress=False)
    link_of = shadow.contact_link[res.contacts]  # B,4 link index of each selected contact
    assert (link_of[:, 0] == shadow.link_names.index(shadow.spec.fingers["thumb"].link)).all()
    assert (link_of[:, 1] == shadow.link_names.index("palm")).all()
    # the free slots really draw from the whole hand (64 draws would all hit 2 links by chance
    # with probability ~1e-40)
    free = shadow.contact_link[synth.draw_contacts((64, 4), torch.Generator().manual_seed(1))[:, 2:]]
    assert len(set(free.reshape(-1).tolist())) > 2
    with pytest.raises(ValueError, match="contact_slots names 5 slots, more than synthesis.n_contacts=4"):
        dataclasses.replace(cfg, contact_slots=("thumb",) * 5)  # refused with the config, before any synthesis
    with pytest.raises(ValueError, match=r"contact_slots: \['nolink'\]"):
        Synthesiser(shadow, objects("bottle", 0), dataclasses.replace(cfg, contact_slots=("nolink",)))
    # The default thumb slot with contact links that leave the thumb out: said, not ignored.
    with pytest.raises(ValueError, match=r"contact_slots \['thumb'\] are not among synthesis.contact_links"):
        Synthesiser(shadow, objects("bottle", 0), SynthesisConfig(contact_links=("index", "middle")))
    assert SynthesisConfig().contact_slots == ("thumb",)


def test_pens_default_to_a_pinch_of_three_finger_pads_on_any_hand(hand_models, objects):
    """The built-in pen settings name finger roles, which each hand maps to its own distal
    links (three contacts, one slot on each finger's), and start from the hand's pinch pose
    (both hands have one)."""
    for name in ("shadow", "allegro"):
        hand = hand_models(name)
        synth = Synthesiser(hand, objects("pen", 0), SynthesisConfig())
        tips = {hand.spec.fingers[r].link for r in ("thumb", "index", "middle")}
        assert {hand.link_names[int(k)] for k in hand.contact_link[synth.candidates]} == tips
        assert synth.cfg.init_preshape == "pinch" and synth.cfg.accept_fc == 3.0
        assert synth.cfg.contact_slots == ("thumb", "index", "middle") and synth.cfg.n_contacts == 3
        for role, cand in zip(synth.cfg.contact_slots, synth.slot_candidates):
            assert {hand.link_names[int(k)] for k in hand.contact_link[cand]} == {hand.spec.fingers[role].link}
        # every drawn contact sits on its slot's finger: one per finger
        drawn = hand.contact_link[synth.draw_contacts((64, 3), torch.Generator().manual_seed(0))]
        for k, role in enumerate(synth.cfg.contact_slots):
            assert (drawn[:, k] == hand.link_names.index(hand.spec.fingers[role].link)).all()
        pose = initial_poses(hand, objects("pen", 0), 4, synth.cfg, torch.Generator().manual_seed(0))
        pinch = hand.named_pose("pinch").qpos[0]
        span = hand.joint_upper - hand.joint_lower
        # every joint starts at the pinch, within the jitter (clamped into the limits)
        assert ((pose.qpos - pinch).abs() <= synth.cfg.init_jitter * span + 1e-6).all()


def test_pens_start_from_above_with_the_fingers_across_the_barrel(shadow, objects, monkeypatch):
    """The pen's built-in settings: palms face surface points whose normal is within ~14 deg of
    vertical, and no initial finger direction lies within 50 deg of the barrel (the pen lies
    along x); the plain settings draw both from everywhere."""
    from dextog_dist.grasp.synthesis import principal_axis

    pen = objects("pen", 0)
    axis = principal_axis(pen.surface_points(0.0, 4096, seed=0)[0][0])
    assert axis.abs()[0] > 0.99  # the barrel's direction
    cfg = SynthesisConfig().for_family("pen")
    assert cfg.init_normal_min_z == 0.97 and cfg.init_axis_angle_deg == 50.0
    palm_local = shadow.palm(shadow.link_poses(shadow.reference_pose(1)))[1][0]
    for c, from_above in ((cfg, True), (dataclasses.replace(cfg, init_normal_min_z=-0.3, init_axis_angle_deg=0.0), False)):
        pose = initial_poses(shadow, pen, 256, c, torch.Generator().manual_seed(1))
        R = pose.rotation()
        palm_z = (R @ palm_local)[:, 2]  # the palm faces -normal: down when approaching from above
        fingers = R @ shadow.finger_direction_local
        off_axis = torch.rad2deg(torch.arccos((fingers @ axis).abs().clamp(max=1.0)))
        if from_above:
            assert (palm_z < -0.96).all() and off_axis.min() >= 50.0 - 1e-3
        else:
            assert palm_z.max() > 0.0 and off_axis.min() < 20.0
    # An object with no surface that steep (here a stapler whose normals are made to lean at
    # least 60 deg off vertical) falls back to the plain rule with a warning instead of failing.
    stapler = objects("stapler", 0)
    real = stapler.surface_points

    def leaning(*args, **kw):
        p, nrm = real(*args, **kw)
        return p, torch.cat((nrm[..., :2], nrm[..., 2:].clamp(max=0.5)), -1)

    monkeypatch.setattr(stapler, "surface_points", leaning)
    with pytest.warns(UserWarning, match="init_normal_min_z"):
        pose = initial_poses(shadow, stapler, 8, cfg, torch.Generator().manual_seed(0))
    assert pose.batch_size[0] == 8 and torch.isfinite(pose.trans).all()
    with pytest.raises(ConfigError, match="init_axis_angle_deg"):
        SynthesisConfig(init_axis_angle_deg=90.0)
    with pytest.raises(ConfigError, match="init_normal_min_z"):
        SynthesisConfig(init_normal_min_z=float("nan"))
