"""The lift test on constructed grasps: a side grasp wrapped around a bottle lifts it, an open
hand beside it does not, and the squeeze targets move the pads along their normals."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.config import LiftConfig
from dextog_dist.pose import GraspPose

pytest.importorskip("sapien")

# The side-wrap bottle grasp (dextog_dist.grasp.examples): the other tests import these names.
from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q  # noqa: E402
from dextog_dist.grasp.examples import BOTTLE_WRAP_R as _WRAP_R  # noqa: E402
from dextog_dist.grasp.examples import BOTTLE_WRAP_T as _WRAP_T  # noqa: E402


def _pose(R, t, q):
    return GraspPose.from_matrix(torch.tensor([R]), torch.tensor([t]), torch.tensor([q]))


def _wrap_and_beside() -> tuple[GraspPose, GraspPose]:
    """The side wrap, and the same wrist moved 3 cm further from the axis with the fingers open:
    nothing to hold."""
    return (_pose(_WRAP_R, _WRAP_T, _WRAP_Q),
            _pose(_WRAP_R, [_WRAP_T[0] + 0.03, _WRAP_T[1], _WRAP_T[2]], [0.0] * 22))


def test_wrapping_grasp_lifts_and_open_hand_beside_does_not(shadow, objects):
    from dextog_dist.sim.lift import lift_test

    bottle = objects("bottle", 0)
    pose = torch.cat(_wrap_and_beside())
    res = lift_test(shadow, bottle.folder, pose, LiftConfig())
    assert res.success.tolist() == [True, False]
    assert res.rise_m[0] > 0.04  # rose with the hand (5 cm lift)
    assert res.rise_m[1].abs() < 0.005  # stayed on the ground
    assert res.slip_m[1] > 0.04


def test_no_grasps_give_an_empty_result(shadow, objects):
    from dextog_dist.sim.lift import failure_modes, lift_test

    res = lift_test(shadow, objects("bottle", 0).folder, _pose(_WRAP_R, _WRAP_T, _WRAP_Q)[:0], LiftConfig())
    assert res.success.shape == res.grip_n.shape == (0,) and failure_modes(res) == []


def test_failure_modes_tell_a_hand_that_leaves_the_object_from_a_loose_one(shadow, objects):
    """The wrap lifts, gripping mostly sideways; the open hand beside the bottle barely touches
    it (loose); an open hand palm-down on the cap, its pads 2 mm into it, grips hard but only
    downwards (the ground carries several times the bottle's weight, the hand's force is mostly
    vertical) and goes up without the bottle (left)."""
    from dextog_dist.grasp.examples import palm_down_over_top
    from dextog_dist.sim.lift import failure_modes, lift_test

    bottle = objects("bottle", 0)
    on_cap = palm_down_over_top(shadow, bottle, -0.002, fingers=(2, 3))  # middle and ring 2 mm into the cap
    wrap, beside = _wrap_and_beside()
    cfg = LiftConfig()
    res = lift_test(shadow, bottle.folder, torch.cat([wrap, beside, on_cap]), cfg)
    assert failure_modes(res, cfg) == ["lifted", "loose", "left"]
    assert res.weight_n.tolist() == pytest.approx([0.3 * 9.81] * 3, rel=1e-3)  # the stated 300 g
    assert res.ground_n[2] > 5 * res.weight_n[2] and res.grip_n[1] < res.weight_n[1]
    assert res.grip_n[2] > 3 * res.weight_n[2] and res.rise_m[2] < 0.5 * cfg.lift_m
    # The wrap's grip is mostly horizontal, the press on the cap mostly vertical.
    assert res.grip_xy_n[0] > 0.5 * res.grip_n[0] and res.grip_xy_n[2] < 0.5 * res.grip_n[2]
    assert res.grip_xy_n[0] > 3 * res.weight_n[0]


def test_slip_is_measured_from_the_closed_grip_or_from_the_grasp(shadow, objects):
    """The two references differ by the closing's own movement (``close_slip_m``): the
    displacements obey the triangle inequality, and the physics is the same either way."""
    from dextog_dist.config import ConfigError
    from dextog_dist.sim.lift import lift_test

    bottle = objects("bottle", 0)
    poses = torch.cat(_wrap_and_beside())
    closed = lift_test(shadow, bottle.folder, poses, LiftConfig(slip_from="closed"))
    grasp = lift_test(shadow, bottle.folder, poses, LiftConfig(slip_from="grasp"))
    assert torch.allclose(closed.close_slip_m, grasp.close_slip_m) and torch.allclose(closed.rise_m, grasp.rise_m)
    assert (grasp.slip_m <= closed.slip_m + closed.close_slip_m + 1e-6).all()
    assert (grasp.slip_m >= (closed.slip_m - closed.close_slip_m).abs() - 1e-6).all()
    assert closed.success.tolist() == grasp.success.tolist() == [True, False]
    with pytest.raises(ConfigError, match="slip_from"):
        LiftConfig(slip_from="start")


def test_slip_is_read_at_the_objects_centre_or_at_its_base_origin(shadow, objects):
    """The centre is the bounding-box centre of the object at rest (half a standing bottle's
    height up); the open hand rises 5 cm past a bottle that stays put, so every point of the
    bottle slips by the lift in the hand's frame, whichever point is read."""
    from dextog_dist.config import ConfigError
    from dextog_dist.sim.lift import lift_test, slip_point

    bottle = objects("bottle", 0)
    pts = bottle.surface_points(0.0, 4096, seed=1)[0][0]
    centre = slip_point(bottle.folder, LiftConfig())
    assert centre[2] == pytest.approx(float(pts[:, 2].max() + pts[:, 2].min()) / 2, abs=2e-3)
    assert centre[2] > 0.05 and abs(centre[0]) < 2e-3 and abs(centre[1]) < 2e-3  # a round bottle on its axis
    assert slip_point(bottle.folder, LiftConfig(slip_point="origin")).tolist() == [0.0, 0.0, 0.0]
    poses = torch.cat(_wrap_and_beside())
    at_centre = lift_test(shadow, bottle.folder, poses, LiftConfig(slip_point="centre"))
    at_origin = lift_test(shadow, bottle.folder, poses, LiftConfig(slip_point="origin"))
    assert at_centre.success.tolist() == at_origin.success.tolist() == [True, False]
    assert float(at_centre.slip_m[1]) == pytest.approx(0.05, abs=3e-3)
    assert float(at_origin.slip_m[1]) == pytest.approx(0.05, abs=3e-3)
    with pytest.raises(ConfigError, match="slip_point"):
        LiftConfig(slip_point="top")


def test_lift_physics_does_not_depend_on_what_the_process_built_before(shadow, objects):
    """ManiSkill rewrites PhysX's process-wide defaults when it builds an env; the lift test sets
    its own for its scenes, so the same grasp rises and slips the same after such a change, and
    the process's settings are put back afterwards."""
    from sapien import physx

    from dextog_dist.sim.lift import lift_test

    bottle = objects("bottle", 0)
    wrap = _pose(_WRAP_R, _WRAP_T, _WRAP_Q)
    cfg = LiftConfig()
    first = lift_test(shadow, bottle.folder, wrap, cfg)
    shape, body = physx.get_shape_config(), physx.get_body_config()  # copies
    physx.set_shape_config(contact_offset=0.05)  # what an env with other settings leaves
    physx.set_body_config(solver_position_iterations=2)
    try:
        again = lift_test(shadow, bottle.folder, wrap, cfg)
        assert physx.get_body_config().solver_position_iterations == 2  # restored, not left at the test's
        assert physx.get_shape_config().contact_offset == pytest.approx(0.05)
    finally:
        physx.set_shape_config(shape)
        physx.set_body_config(body)
    assert again.rise_m.tolist() == first.rise_m.tolist()
    assert again.slip_m.tolist() == first.slip_m.tolist()


def test_lift_physics_solves_contacts_at_least_as_finely_as_the_task_envs():
    """The lift test filters grasps for the task envs: its contact solve is at least as converged
    as theirs (position iterations per simulated second, the budget success follows: sim.envs)
    with the same contact offset, so it does not drop grasps the envs would hold."""
    from dextog_dist.sim import envs

    cfg = LiftConfig()
    assert cfg.solver_position_iterations / cfg.timestep >= envs.SOLVER_POSITION_ITERATIONS * envs.SIM_FREQ
    assert cfg.contact_offset_m == envs.CONTACT_OFFSET_M


def test_squeeze_targets_move_pads_along_normals(shadow):
    from dextog_dist.sim.lift import squeeze_targets

    pose = _pose(_WRAP_R, _WRAP_T, [0.1] * 22)  # away from the limits: every pad can move freely
    q = squeeze_targets(shadow, pose, 0.005)
    tips0, normals = shadow.fingertips(shadow.link_poses(pose))
    moved = GraspPose(trans=pose.trans, rot6d=pose.rot6d, qpos=q, batch_size=[1])
    tips1, _ = shadow.fingertips(shadow.link_poses(moved))
    along = ((tips1 - tips0) * normals).sum(-1)
    assert torch.allclose(along, torch.full_like(along, 0.005), atol=1.5e-3), along
    assert (q >= shadow.joint_lower - 1e-6).all() and (q <= shadow.joint_upper + 1e-6).all()


def test_floating_root_qpos_round_trips():
    import numpy as np
    from scipy.spatial.transform import Rotation

    from dextog_dist.sim.floating import root_pose, root_qpos

    R = Rotation.random(16, random_state=0).as_matrix()
    t = np.random.default_rng(0).normal(size=(16, 3))
    R2, t2 = root_pose(root_qpos(R, t))
    assert np.allclose(R, R2, atol=1e-9) and np.allclose(t, t2)


def test_floating_urdf_places_the_hand_like_fk(random_pose, shadow):
    """SAPIEN with the six root joints set from a pose puts every link where our FK does."""
    import numpy as np
    import sapien

    from dextog_dist.sim.floating import ROOT_JOINTS, floating_urdf, root_qpos

    pose = random_pose(shadow, 1, seed=3)
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    art = loader.load(str(floating_urdf(shadow)))
    assert art.dof == 6 + shadow.num_joints
    value = dict(zip(ROOT_JOINTS, root_qpos(pose.rotation().double().numpy(), pose.trans.double().numpy())[0]))
    value.update(zip(shadow.joint_names, pose.qpos[0].double().tolist()))
    art.set_qpos(np.array([value[j.name] for j in art.get_active_joints()]))
    lp = shadow.link_poses(pose)
    for i, name in enumerate(shadow.link_names):
        link = art.find_link_by_name(name)
        assert np.allclose(link.get_pose().p, lp.t[0, i].double().numpy(), atol=1e-5), name


def _turned_by(folder, torque: float, seconds: float = 0.5) -> float:
    """The joint value after ``seconds`` of a constant joint torque on a fixed object, its joint
    sprung as the lift test and the task environments spring it."""
    import numpy as np
    import sapien

    from dextog_dist.sim.envs import stated_stiffness
    from dextog_dist.sim.lift import _object_joint_drives, physx_defaults

    # The lift test's solver settings, not whatever an env built earlier in the process left as
    # PhysX's process-wide defaults (the damped turn depends on the iterations).
    with physx_defaults(LiftConfig()):
        scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
        scene.set_timestep(0.005)
        loader = scene.create_urdf_loader()
        loader.fix_root_link = True
        art = loader.load(str(folder / "object_novisual.urdf"))
        _object_joint_drives(art, stated_stiffness(folder))
        for _ in range(int(seconds / 0.005)):
            art.set_qf(np.array([torque]))
            scene.step()
    return float(art.get_qpos()[0])


def test_object_springs_follow_the_object(objects):
    """A cap is not sprung back (0.05 N m for 1 s turns it past theta 0.6, half a turn counting 1;
    the 0.5 N m/rad it had before would hold it at 0.1 rad),
    a stapler arm stays near rest against a small torque, a pump head holds up its weight."""
    from dextog_dist.sim.envs import PRISMATIC_SPRING, joint_drive

    bottle, stapler = objects("bottle", 0), objects("stapler", 0)
    assert bottle.joint.stiffness == 0.0 and stapler.joint.stiffness == 0.2
    assert joint_drive("revolute", None)[0] > 0 and joint_drive("prismatic", 5.0)[0] == PRISMATIC_SPRING
    cap = _turned_by(bottle.folder, 0.05, seconds=1.0)  # damping-limited: ~2.5 rad/s
    assert float(bottle.theta(torch.tensor(cap))) > 0.6
    arm = _turned_by(stapler.folder, 0.01)  # 0.01 N m against 0.2 N m/rad: 0.05 rad at most
    assert 0 < arm < 0.06
    pump = _turned_by(objects("spray_press", 0).folder, 0.0)  # only gravity on the head
    assert abs(pump) < 1e-3
