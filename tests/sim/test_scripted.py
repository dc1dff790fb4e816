"""The scripted verifier's task actions, checked geometrically: the press targets move only
the actuating finger, by the stated distance; the cap twist turns the wrist about the cap axis."""

from __future__ import annotations

import numpy as np
import torch

from dextog_dist.sim.floating import root_pose, root_qpos


def test_press_targets_move_only_the_actuating_pad(shadow):
    from dextog_dist.sim.lift import squeeze_targets

    pose = shadow.named_pose("open", 1)
    pose.qpos = pose.qpos + 0.2  # inside the limits, away from them
    th = shadow.finger_roles.index("thumb")
    dist = torch.full((len(shadow.finger_roles),), 0.005)
    dist[th] = 0.02
    q_sq = squeeze_targets(shadow, pose, 0.005)
    q_pr = squeeze_targets(shadow, pose, dist)
    moved = (q_pr - q_sq).abs()[0] > 1e-6
    thumb_joints = torch.tensor([j.startswith("TH") for j in shadow.joint_names])
    assert moved[thumb_joints].any() and not moved[~thumb_joints].any()
    tips0, normals = shadow.fingertips(shadow.link_poses(pose))
    p = pose.clone()
    p.qpos = q_pr
    tips1, _ = shadow.fingertips(shadow.link_poses(p))
    along = ((tips1 - tips0) * normals).sum(-1)[0]
    assert abs(float(along[th]) - 0.02) < 0.004  # the pad went ~2 cm along its normal
    tips = {}
    # An offset moves the tip by that much beyond its squeeze (down, as a button's travel), from
    # mid-range joints (at a limit a thumb cannot move every way).
    mid = pose.clone()
    mid.qpos = ((shadow.joint_lower + shadow.joint_upper) / 2)[None]
    offset = torch.zeros(1, len(shadow.finger_roles), 3)
    offset[0, th, 2] = -0.01
    for q, name in ((squeeze_targets(shadow, mid, 0.005), "squeeze"),
                    (squeeze_targets(shadow, mid, 0.005, offset=offset), "press")):
        mid.qpos = q
        tips[name] = shadow.fingertips(shadow.link_poses(mid))[0]
    torch.testing.assert_close(tips["press"] - tips["squeeze"], offset, atol=5e-4, rtol=0)


def test_twist_path_turns_the_wrist_about_the_cap_axis():
    from dextog_dist.sim.scripted import _twist_path

    R0 = np.eye(3)
    start = root_qpos(R0[None], np.array([[0.05, 0.0, 0.2]]))[0]
    centre = np.array([0.01, 0.0, 0.19])
    path = _twist_path(start, centre, np.pi / 2, 10)
    R, t = root_pose(path)
    assert path.shape == (11, 6)
    r = np.linalg.norm(t[:, :2] - centre[:2], axis=1)
    np.testing.assert_allclose(r, 0.04, atol=1e-9)  # stays on its circle about the axis
    np.testing.assert_allclose(t[:, 2], 0.2, atol=1e-9)
    np.testing.assert_allclose(t[-1], [0.01, 0.04, 0.2], atol=1e-9)  # a quarter turn anticlockwise
    np.testing.assert_allclose(R[-1], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-9)


def test_twist_actions_stay_within_the_root_limits_and_turn_the_whole_angle():
    """The planned turn is never clamped by the controller (every normalised action within
    [-1, 1]), so summed up it reaches the asked angle; a bigger turn takes more steps."""
    from dextog_dist.sim.agent import ROOT_DELTA_M, ROOT_DELTA_RAD
    from dextog_dist.sim.scripted import _twist_path, twist_actions

    start = root_qpos(np.eye(3)[None], np.array([[0.06, 0.02, 0.2]]))[0]
    centre = np.array([0.0, 0.0, 0.2])
    a = twist_actions(start, centre, 2.2, 20)
    assert np.abs(a).max() <= 1.0 and len(a) >= 2.2 / ROOT_DELTA_RAD
    scale = np.array([ROOT_DELTA_M] * 3 + [ROOT_DELTA_RAD] * 3)
    end = start + (a * scale).sum(0)
    R, t = root_pose(end[None])
    R_want, t_want = root_pose(_twist_path(start, centre, 2.2, 4)[-1:])
    np.testing.assert_allclose(R[0], R_want[0], atol=1e-6)
    np.testing.assert_allclose(t[0], t_want[0], atol=1e-6)
    assert len(twist_actions(start, centre, 0.5, 20)) == 20 < len(a)


def test_twist_planning_ends_at_gimbal_lock():
    """A wrist at the root's gimbal lock (XYZ pitch pi/2): the first Euler steps of any turn are
    large whatever the step count. Planning must still end (it used to lengthen the path without
    bound: the CI hung in the eval test) with at most 90 steps, all within [-1, 1], and the
    planned path must still end at the turned pose."""
    from dextog_dist.sim.scripted import _twist_path, twist_actions

    tilt = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # pitch pi/2 about y
    Rx = np.array([[1.0, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    start = root_qpos((Rx @ tilt)[None], np.array([[0.05, 0.0, 0.2]]))[0]
    centre = np.array([0.0, 0.0, 0.2])
    a = twist_actions(start, centre, 2.2, 20)
    assert np.abs(a).max() <= 1.0 and 20 <= len(a) <= 90
    R, _ = root_pose(_twist_path(start, centre, 2.2, 50)[-1:])
    R_want, _ = root_pose(_twist_path(start, centre, 2.2, 1)[-1:])
    np.testing.assert_allclose(R, R_want, atol=1e-9)
