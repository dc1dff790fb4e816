"""The paper's rule filters on constructed hand poses and fingertip configurations."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.config import RuleConfig
from dextog_dist.pose import GraspPose
from dextog_dist.grasp.rules import Surface, cap_rule, rule_pass, stapler_rule, surface_distance, surfel_radius, trigger_rule


def _surface(obj, name, q=0.0) -> Surface:
    pts, nrm = obj.label_points(name, q)
    return Surface(pts, nrm, surfel_radius(obj.labels[name][1]))


def test_pen_rule_thumb_on_the_button_passes_3mm_away_fails(thumb_at, shadow):
    from dextog_dist.objects.model import ObjectModel

    pen = ObjectModel.generated("pen", 0)
    button, normal = pen.label_points("button_top_surface")
    centre = button[0].mean(0)
    targets = torch.stack([centre, centre + 0.003 * pen.labels["button_top_surface"][3], centre + torch.tensor([0.002, 0, 0])])
    ok = rule_pass("pen_press", shadow, pen, thumb_at(shadow, targets))
    assert ok.tolist() == [True, False, True]  # on it; 3 mm off (> 2.5 mm); 2 mm off (within)
    # Thresholds come from config.
    assert rule_pass("pen_press", shadow, pen, thumb_at(shadow, targets[1:2]), cfg=RuleConfig(pen_mm=3.5)).item()


def test_spray_press_rule_follows_the_pressed_button(thumb_at, shadow):
    from dextog_dist.objects.model import ObjectModel

    spray = ObjectModel.generated("spray_press", 0)
    top, _ = spray.label_points("button_top_surface", spray.joint.upper)
    pose = thumb_at(shadow, top[0].mean(0)[None])
    assert rule_pass("spray_press", shadow, spray, pose, object_q=spray.joint.upper).item()
    assert not rule_pass("spray_press", shadow, spray, pose, object_q=0.0).item()  # the button came back up


def test_surface_distance_is_the_height_over_a_flat_label():
    xs = torch.linspace(-0.02, 0.02, 9)
    grid = torch.stack(torch.meshgrid(xs, xs, indexing="ij"), -1).reshape(-1, 2)
    pts = torch.cat((grid, torch.zeros(len(grid), 1)), -1)
    surf = Surface(pts[None], torch.tensor([0.0, 0, 1]).expand(1, len(pts), 3), surfel_radius(pts))
    probe = torch.tensor([[[0.0025, 0.0025, 0.004], [0.0, 0.0, -0.001], [0.05, 0.0, 0.0]]])
    d = surface_distance(probe, surf)[0]
    torch.testing.assert_close(d[:2], torch.tensor([0.004, 0.001]), atol=1e-6, rtol=0)  # not 4.3 / 3.7 mm
    assert abs(float(d[2]) - (0.05 - 0.02 - surf.radius)) < 1e-6


def _stapler_tips(top: Surface, bottom: Surface, thumb_on: str, finger: str = "index", facing: bool = True):
    """Fingertips (thumb, index, middle, ring, little) on the given surfaces, pads facing them."""
    on = {"top": top, "bottom": bottom}
    a, b = on[thumb_on], on["bottom" if thumb_on == "top" else "top"]
    sign = -1.0 if facing else 1.0
    tips = torch.full((1, 5, 3), 1.0)  # the rest far away
    pads = torch.tensor([0.0, 0, 1]).expand(1, 5, 3).clone()
    tips[0, 0], pads[0, 0] = a.points[0, 0] + 0.002 * a.normals[0, 0], sign * a.mean_normal[0]
    k = {"index": 1, "middle": 2}[finger]
    tips[0, k], pads[0, k] = b.points[0, 5] + 0.002 * b.normals[0, 5], sign * b.mean_normal[0]
    return tips, pads


def test_stapler_rule_forward_reversed_and_wrong_way(objects):
    st = objects("stapler", 2)
    top, bottom = _surface(st, "top_surface"), _surface(st, "bottom_surface")
    roles = ("thumb", "index", "middle", "ring", "little")
    for thumb_on in ("top", "bottom"):  # the reversed case passes too
        for finger in ("index", "middle"):
            tips, pads = _stapler_tips(top, bottom, thumb_on, finger)
            assert stapler_rule(tips, pads, roles, top, bottom, 0.005).item(), (thumb_on, finger)
    tips, pads = _stapler_tips(top, bottom, "top", facing=False)
    assert not stapler_rule(tips, pads, roles, top, bottom, 0.005).item()
    tips, pads = _stapler_tips(top, bottom, "top")
    tips[0, 1] += 0.01 * bottom.normals[0, 5]  # index 12 mm below the base
    assert not stapler_rule(tips, pads, roles, top, bottom, 0.005).item()


def test_trigger_rule_needs_the_pad_to_face_the_trigger(objects):
    sp = objects("spray_trigger", 0)
    trig = _surface(sp, "trigger_outer_surface")
    roles = ("thumb", "index", "middle", "ring", "little")
    tips = torch.full((2, 5, 3), 1.0)
    tips[:, 1] = trig.points[0, 3] + 0.003 * trig.normals[0, 3]
    pads = torch.zeros(2, 5, 3)
    pads[0, 1], pads[1, 1] = -trig.mean_normal[0], trig.mean_normal[0]  # facing it / facing away
    both = Surface(trig.points.expand(2, -1, -1), trig.normals.expand(2, -1, -1), trig.radius)
    assert trigger_rule(tips, pads, roles, both, 0.005).tolist() == [True, False]


def _rotation_taking(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The rotation (3,3) about a x b taking unit vector a onto unit vector b (Rodrigues)."""
    v, c = torch.linalg.cross(a, b), torch.dot(a, b)
    K = torch.tensor([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return torch.eye(3) + K + K @ K / (1 + c)


def test_trigger_soft_rule_wants_the_index_pad_pointing_into_the_trigger(shadow, objects):
    """The guided synthesiser's trigger term: with the index tip 1 mm off the trigger, zero while
    the pad points into it within acos(TRIGGER_FACING) (~53 deg), then 0.01 per unit of cosine."""
    from dextog_dist.grasp.rules import TRIGGER_FACING, rule_energy

    sp = objects("spray_trigger", 0)
    trig = _surface(sp, "trigger_outer_surface")
    n = trig.mean_normal[0]
    i = shadow.finger_roles.index("index")
    open_ = shadow.named_pose("open")
    tips, pads = shadow.fingertips(shadow.link_poses(open_))
    side = torch.nn.functional.normalize(torch.linalg.cross(n, torch.tensor([0.0, 1.0, 0.0])), dim=0)
    target = trig.points[0, 0] + 0.001 * trig.normals[0, 0]
    energies, cosines = [], []
    for deg in (0.0, 45.0, 60.0, 80.0):
        a = torch.deg2rad(torch.tensor(deg))
        d = -torch.cos(a) * n + torch.sin(a) * side  # the wanted pad direction
        Q = _rotation_taking(pads[0, i], d)
        R = Q @ open_.rotation()[0]
        t = target - Q @ (tips[0, i] - open_.trans[0])
        pose = GraspPose.from_matrix(R[None], t[None], open_.qpos)
        lp = shadow.link_poses(pose)
        tip, pad = (x[0, i] for x in shadow.fingertips(lp))
        assert torch.allclose(tip, target, atol=1e-5) and torch.allclose(pad, d, atol=1e-5)
        energies.append(float(rule_energy("spray_trigger", shadow, sp, lp)[0]))
        cosines.append(float(torch.dot(d, n)))
    assert energies[0] == 0.0 and energies[1] == 0.0  # 45 deg off: within ~53
    for e, c in zip(energies[2:], cosines[2:]):
        assert e == pytest.approx(0.01 * (c + TRIGGER_FACING), abs=1e-6) and e > 0


def test_cap_rule_every_fingertip_near_the_centre():
    centre = torch.tensor([[0.0, 0.0, 0.2]])
    ring = torch.tensor([[0.02 * torch.cos(torch.tensor(a)), 0.02 * torch.sin(torch.tensor(a)), 0.2] for a in
                         (0.0, 1.2, 2.4, 3.6, 4.8)])[None]
    assert cap_rule(ring, centre, 0.025).item()
    far = ring.clone()
    far[0, 4, 2] += 0.02  # the little finger 2.8 cm away
    assert not cap_rule(far, centre, 0.025).item()


def test_rule_refuses_the_wrong_family_and_agnostic_task(shadow):
    from dextog_dist.objects.model import ObjectModel

    pen = ObjectModel.generated("pen", 0)
    pose = shadow.named_pose("open")
    with pytest.raises(ValueError, match="stapler objects"):
        rule_pass("stapler_click", shadow, pen, pose)
    with pytest.raises(ValueError, match="task-agnostic"):
        rule_pass("lift_and_hold", shadow, pen, pose)
    with pytest.raises(KeyError, match="unknown task"):
        rule_pass("juggle", shadow, pen, pose)


def test_rule_energy_is_zero_on_the_button_and_grows_off_it(thumb_at, shadow):
    from dextog_dist.grasp.rules import rule_energy
    from dextog_dist.objects.model import ObjectModel

    pen = ObjectModel.generated("pen", 0)
    button, _ = pen.label_points("button_top_surface")
    centre = button[0].mean(0)
    up = pen.labels["button_top_surface"][3]
    pose = thumb_at(shadow, torch.stack([centre, centre + 0.01 * up, centre + 0.02 * up]))
    button_only = RuleConfig(pen_grip_weight=0.0)  # the holding pads' term is tested below
    e = rule_energy("pen_press", shadow, pen, shadow.link_poses(pose), cfg=button_only)
    assert e[0] == 0  # on the button: the soft rule is met
    # Off it, the energy is the height above half the threshold (thumb or index, the nearer).
    half = 0.5 * RuleConfig().pen_mm * 1e-3
    assert abs(float(e[1]) - (0.01 - half)) < 1e-3 and abs(float(e[2]) - (0.02 - half)) < 1e-3
    # Differentiable in the pose: the gradient of the height moves the thumb towards the button.
    p = pose[1:2].clone()
    p.trans = p.trans.clone().requires_grad_(True)
    rule_energy("pen_press", shadow, pen, shadow.link_poses(p), cfg=button_only).sum().backward()
    assert float((p.trans.grad[0] * up).sum()) > 0.5
    # With the holding term (the default), the open hand's index and middle, off the barrel, add
    # their distances: the thumb on the button no longer meets the soft rule.
    full = rule_energy("pen_press", shadow, pen, shadow.link_poses(pose))
    assert (full > e + 0.01).all()


def test_pen_holding_term_is_the_distance_beyond_the_tolerance_and_the_pads_facing():
    """A fingertip 0.5 mm off the pen's surface with its pad facing it holds (0); 5 mm off it
    is 4 mm short (tolerance 1 mm); a pad facing away adds 0.01 x (1 + FACING)."""
    from dextog_dist.grasp.rules import FACING, _holding
    from dextog_dist.objects.model import ObjectModel

    pen = ObjectModel.generated("pen", 0)
    pts, nrm = pen.surface_points(0.0, 256, seed=0)
    barrel = (pts[0, :, 0].abs() < 0.03) & (nrm[0, :, 2].abs() < 0.5)  # the barrel's sides, away from its ends
    p, n = pts[0, barrel][:8], nrm[0, barrel][:8]
    h = _holding(pen, torch.cat([p + 0.0005 * n, p + 0.005 * n, p + 0.0005 * n]), torch.cat([-n, -n, n]), 0.0, 1e-3)
    torch.testing.assert_close(h[:8], torch.zeros(8), atol=2e-4, rtol=0)
    torch.testing.assert_close(h[8:16], torch.full((8,), 0.004), atol=3e-4, rtol=0)
    # (the normal is the distance field's gradient: on the barrel's flats it leans a little
    # from the mesh normal near an edge)
    torch.testing.assert_close(h[16:], torch.full((8,), 0.01 * (1 + FACING)), atol=2e-3, rtol=0)


def test_actuating_fingers_pick_the_finger_on_the_part(thumb_at, shadow):
    from dextog_dist.grasp.rules import actuating_fingers
    from dextog_dist.objects.model import ObjectModel

    pen = ObjectModel.generated("pen", 0)
    button, _ = pen.label_points("button_top_surface")
    pose = thumb_at(shadow, button[0].mean(0)[None])
    roles = shadow.finger_roles
    assert actuating_fingers("pen_press", shadow, pen, pose)[0].tolist() == [r == "thumb" for r in roles]
    trig = ObjectModel.generated("spray_trigger", 0)
    assert actuating_fingers("spray_trigger", shadow, trig, pose)[0].tolist() == [r == "index" for r in roles]
    assert not actuating_fingers("cap_twist", shadow, ObjectModel.generated("bottle", 0), pose).any()


from dextog_dist.grasp.examples import CAP_TWIST_Q as _CAP_Q  # noqa: E402
from dextog_dist.grasp.examples import CAP_TWIST_R as _CAP_R  # noqa: E402
from dextog_dist.grasp.examples import CAP_TWIST_T as _CAP_T  # noqa: E402


def test_cap_soft_rule_is_met_by_a_grasp_without_self_penetration(shadow):
    """The cap rule's soft energy must have zeros the hand can reach: five pads within half of
    the 2.5 cm radius overlap (the guided synthesiser then kept none), within CAP_SOFT of it
    they need not. A real cap grasp is a zero of it, and 3.6 cm summed from a zero at 0.5."""
    from dextog_dist.grasp import rules
    from dextog_dist.objects.model import ObjectModel

    bottle = ObjectModel.generated("bottle", 0)
    pose = GraspPose.from_matrix(torch.tensor([_CAP_R]), torch.tensor([_CAP_T]), torch.tensor([_CAP_Q]))
    lp = shadow.link_poses(pose)
    assert rules.rule_pass("cap_twist", shadow, bottle, pose)[0]
    assert float(shadow.self_penetration(lp, shadow.collision_points(lp))[0]) < 1e-4
    assert float(rules.rule_energy("cap_twist", shadow, bottle, lp)[0]) == 0.0
    tips, _ = shadow.fingertips(lp)
    d = (tips - bottle.label_point("cap_centre", bottle.joint_states(0.0, 1))[:, None]).norm(dim=-1)[0]
    half = 0.5 * RuleConfig().cap_cm * 1e-2
    assert float(torch.relu(d - half).sum()) > 0.02  # what the old target (half of cap_cm) asked
