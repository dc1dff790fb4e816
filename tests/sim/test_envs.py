"""DexTOG-v1 on the CPU backend: spaces, seeded resets, the scripted verifier on known grasps."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.pose import GraspPose

pytest.importorskip("mani_skill")


@pytest.fixture(scope="module")
def grasps():
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    wrap = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    beside = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([[_WRAP_T[0] + 0.03, _WRAP_T[1], _WRAP_T[2]]]),
                                   torch.zeros(1, 22))
    return torch.cat([wrap, beside])


@pytest.fixture(scope="module")
def lift_env(objects, grasps):
    from dextog_dist.sim.envs import make_env

    env = make_env("lift_and_hold", objects("bottle", 0).folder, grasps)
    yield env
    env.close()


def test_spaces_and_the_hand_starts_at_the_grasp(lift_env, grasps, shadow):
    # At the origin placement the palm link sits where our FK puts it for the grasp; at a drawn
    # placement it sits there carried by the object's own pose (the grasp is in the object frame).
    from dextog_dist.sim.envs import yaw_matrix

    lp = shadow.link_poses(grasps[0:1])
    palm = lp.t[0, shadow.link_names.index("palm")].double()
    u = lift_env.unwrapped
    obs, info = lift_env.reset(seed=0, options={"grasp_index": 0, "placement": (0.0, 0.0, 0.0)})
    assert lift_env.action_space.shape == (6 + 22,)
    assert obs.shape[0] == 1 and torch.isfinite(obs).all()
    assert torch.allclose(u.agent.robot.links_map["palm"].pose.p[0].double(), palm, atol=1e-4)
    assert torch.allclose(u.goal[0, 6:], grasps.qpos[0], atol=1e-6)
    assert set(info) >= {"success", "reward", "r_t", "r_l", "r_c", "p_d"}
    for seed in (0, 3):
        lift_env.reset(seed=seed, options={"grasp_index": 0})
        x, y, yaw = u.placement[0].double().tolist()
        assert x == y == 0.0 and -torch.pi <= yaw < torch.pi  # lift-and-hold stands the object upright
        q = u.obj.pose.q[0].double()
        assert torch.allclose(q, torch.tensor([torch.cos(torch.tensor(yaw / 2)), 0, 0, torch.sin(torch.tensor(yaw / 2))],
                                              dtype=torch.float64), atol=1e-5)
        want = yaw_matrix(torch.tensor([yaw], dtype=torch.float64))[0] @ palm
        assert torch.allclose(u.agent.robot.links_map["palm"].pose.p[0].double(), want, atol=1e-4)
        assert torch.allclose(u.start_local[0].double(), u.grasp_table[0].double(), atol=1e-5)


def test_placements_follow_the_task_and_the_seed(objects):
    # A stapler lies anywhere in the stated square at any yaw; the same seed places it the same way.
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q, BOTTLE_WRAP_R, BOTTLE_WRAP_T
    from dextog_dist.sim.envs import PLACE_XY_M, make_env

    g = GraspPose.from_matrix(torch.tensor([BOTTLE_WRAP_R]), torch.tensor([BOTTLE_WRAP_T]), torch.tensor([BOTTLE_WRAP_Q]))
    env = make_env("stapler_click", objects("stapler", 0).folder, g)
    try:
        u, seen = env.unwrapped, {}
        for seed in (0, 1, 2, 1):
            env.reset(seed=seed, options={"grasp_index": 0})
            seen.setdefault(seed, []).append(u.placement[0].clone())
            assert torch.allclose(u.obj.pose.p[0, :2], u.placement[0, :2], atol=1e-6)
        places = torch.stack([v[0] for v in seen.values()])
        assert (places[:, :2].abs() <= PLACE_XY_M + 1e-6).all() and (places[:, :2].abs() > 0).all()
        assert torch.equal(seen[1][0], seen[1][1]) and not torch.equal(seen[0][0], seen[2][0])
    finally:
        env.close()


def test_seeded_resets_draw_the_same_grasps(objects, grasps):
    from dextog_dist.sim.envs import make_env

    env = make_env("lift_and_hold", objects("bottle", 0).folder, torch.cat([grasps] * 4))
    draws = []
    for _ in range(2):
        seq = []
        for s in range(6):
            env.reset(seed=s)
            seq.append(int(env.unwrapped.grasp_index[0]))
        draws.append(seq)
    env.close()
    assert draws[0] == draws[1] and len(set(draws[0])) > 1


def test_scripted_verifier_lifts_the_wrap_and_not_the_open_hand(lift_env):
    from dextog_dist.sim.scripted import scripted_episode

    good, bad = scripted_episode(lift_env, 0), scripted_episode(lift_env, 1)
    assert good["success"] and good["rise"] > 0.10 and good["r_c"] == 50.0
    assert not bad["success"] and abs(bad["rise"]) < 0.01


def test_a_verification_episode_does_not_depend_on_the_one_before(lift_env):
    # Each verification episode runs in a rebuilt scene: the wrap's episode is the same fresh,
    # after the open hand's and after a jittered one of its own (without the rebuild PhysX keeps
    # state across resets and the returns drift, see sim.envs).
    from dextog_dist.sim.scripted import scripted_episode

    first = scripted_episode(lift_env, 0)
    scripted_episode(lift_env, 1)
    after_open = scripted_episode(lift_env, 0)
    scripted_episode(lift_env, 0, seed=1, jitter=(0.002, 0.02))
    after_jitter = scripted_episode(lift_env, 0)
    assert first == after_open == after_jitter


def test_jittered_starts_stay_near_the_grasp_and_follow_the_seed(lift_env, grasps):
    # The start jitter (in the object's frame): no jitter starts exactly at the grasp; seeds 1 and
    # 2 each move the root within the stated bounds (a cube of half width 2 mm, a turn of at most
    # 0.02 rad), reproducibly and differently; the hand is where the episode's goal says.
    import numpy as np
    from scipy.spatial.transform import Rotation

    from dextog_dist.sim.floating import root_pose

    u = lift_env.unwrapped
    table = u.grasp_table[0].double().numpy()
    starts = {}
    for seed, jitter in ((0, None), (1, (0.002, 0.02)), (2, (0.002, 0.02)), (1, (0.002, 0.02))):
        opts = {"grasp_index": 0} if jitter is None else {"grasp_index": 0, "start_jitter": jitter}
        lift_env.reset(seed=seed, options=opts)
        starts.setdefault(seed, []).append(u.start_local[0].double().numpy().copy())
        q = u.agent.robot.get_qpos()[0][u._order].double().numpy()
        np.testing.assert_allclose(q, u.goal[0].double().numpy(), atol=1e-5)
    np.testing.assert_allclose(starts[0][0], table, atol=1e-5)
    np.testing.assert_allclose(starts[1][0], starts[1][1], atol=1e-9)  # the same seed, the same start
    R0, t0 = root_pose(table[None, :6])
    for seed in (1, 2):
        R, t = root_pose(starts[seed][0][None, :6])
        shift = np.abs(t - t0).max()
        turn = np.linalg.norm(Rotation.from_matrix(R[0] @ R0[0].T).as_rotvec())
        assert 0 < shift <= 0.002 + 1e-6 and 0 < turn <= 0.02 + 1e-6
        np.testing.assert_allclose(starts[seed][0][6:], table[6:], atol=1e-6)  # fingers as in the grasp
    assert np.abs(starts[1][0] - starts[2][0]).max() > 1e-5
    with pytest.raises(ValueError, match="start_jitter"):
        lift_env.reset(seed=1, options={"grasp_index": 0, "start_jitter": (-0.001, 0.0)})


def test_bad_env_arguments_fail_clearly(objects, grasps):
    from dextog_dist.sim.envs import make_env

    with pytest.raises(ValueError, match="needs a pen object"):
        make_env("pen_press", objects("bottle", 0).folder, grasps)
    with pytest.raises(KeyError, match="unknown task"):
        make_env("juggle", objects("bottle", 0).folder, grasps)
    with pytest.raises(ValueError, match="empty grasp set"):
        make_env("lift_and_hold", objects("bottle", 0).folder, grasps[:0])
    with pytest.raises(ValueError, match="sim_freq must be a positive multiple"):
        make_env("lift_and_hold", objects("bottle", 0).folder, grasps, sim_freq=50)
    with pytest.raises(ValueError, match="solver_iterations must be at least 1"):
        make_env("lift_and_hold", objects("bottle", 0).folder, grasps, solver_iterations=0)
    with pytest.raises(ValueError, match="max_depenetration_velocity must be positive"):
        make_env("lift_and_hold", objects("bottle", 0).folder, grasps, max_depenetration_velocity=0.0)


def test_ppo_defaults_are_the_envs_physics():
    """PPOConfig carries the env's physics to every env the verifier and PPO build (rl.env.ppo_env):
    its defaults must be the env's own, or the config silently runs other physics."""
    from dextog_dist.config import PPOConfig
    from dextog_dist.sim.envs import MAX_DEPENETRATION_M_S, SIM_FREQ, SOLVER_POSITION_ITERATIONS

    cfg = PPOConfig()
    assert (cfg.sim_freq, cfg.solver_iterations, cfg.max_depenetration_velocity) == (
        SIM_FREQ, SOLVER_POSITION_ITERATIONS, MAX_DEPENETRATION_M_S)


def test_solver_iterations_reach_physx(objects, grasps):
    """The env's solver setting is what PhysX runs, on the hand and on the object."""
    from dextog_dist.sim.envs import SOLVER_POSITION_ITERATIONS, make_env

    for n in (7, None):
        kw = {} if n is None else {"solver_iterations": n}
        env = make_env("lift_and_hold", objects("bottle", 0).folder, grasps, **kw)
        env.reset(seed=0)
        u = env.unwrapped
        got = {a._objs[0].solver_position_iterations for a in (u.agent.robot, u.obj)}
        env.close()
        assert got == {n or SOLVER_POSITION_ITERATIONS}


def test_depenetration_speed_bounds_the_object_base_only(objects, grasps):
    """The object's base link gets the env's depenetration bound, its moving part (a stapler's
    arm) keeps PhysX's own default, which is effectively unbounded; None leaves the base so too."""
    from dextog_dist.sim.envs import MAX_DEPENETRATION_M_S, make_env

    got = {}
    for v in (0.05, None, "default"):
        kw = {} if v == "default" else {"max_depenetration_velocity": v}
        env = make_env("lift_and_hold", objects("stapler", 0).folder, grasps, **kw)
        env.reset(seed=0)
        obj = env.unwrapped.obj
        assert len(obj.links) == 2
        got[v] = {link.name == obj.root.name: link._objs[0].get_max_depenetration_velocity() for link in obj.links}
        env.close()
    assert got[0.05][True] == pytest.approx(0.05) and got["default"][True] == pytest.approx(MAX_DEPENETRATION_M_S)
    assert min(got[None][True], got[0.05][False], got["default"][False]) > 1e6


def test_quat_rotate_matches_a_quarter_turn_and_maniskill():
    from mani_skill.utils.geometry.rotation_conversions import quaternion_apply

    from dextog_dist.sim.envs import quat_rotate

    s = 0.5**0.5
    quarter_z = torch.tensor([[s, 0.0, 0.0, s]])  # w x y z: 90 degrees about z takes x to y
    assert torch.allclose(quat_rotate(quarter_z, torch.tensor([1.0, 0.0, 0.0])), torch.tensor([[0.0, 1.0, 0.0]]),
                          atol=1e-6)
    g = torch.Generator().manual_seed(0)
    q = torch.randn(64, 4, generator=g)
    q = q / q.norm(dim=-1, keepdim=True)
    v = torch.randn(64, 3, generator=g)
    assert torch.allclose(quat_rotate(q, v), quaternion_apply(q, v), atol=1e-5)


def test_an_action_sets_the_physx_drive_targets_it_asks(lift_env):
    # The CPU controller writes the PhysX joints' targets itself (agent._direct_drive_config):
    # after a step each joint's target is the controller's accumulated delta target.
    lift_env.reset(seed=0, options={"grasp_index": 0})
    u = lift_env.unwrapped
    a = torch.linspace(-0.5, 0.5, lift_env.action_space.shape[0])[None]
    lift_env.step(a)
    lift_env.step(a)
    for ctrl in u.agent.controller.controllers.values():
        set_now = torch.tensor([j._objs[0].get_drive_target()[0] for j in ctrl.joints])
        assert torch.allclose(set_now, ctrl._target_qpos[0].float(), atol=1e-5)
        start = ctrl._start_qpos[0]
        assert (ctrl._target_qpos[0] - start).abs().max() > 1e-3  # the action moved the targets


def test_a_replanned_grasp_gets_the_plan_it_got_first(objects, grasps):
    # ScriptedPlan keeps each grasp's plan: a reset to a grasp planned before reuses it, and it
    # equals what a fresh plan computes (cap twisting: the finger close and the wrist's twist).
    from dextog_dist.sim.envs import make_env
    from dextog_dist.sim.scripted import ScriptedPlan

    env = make_env("cap_twist", objects("bottle", 0).folder, grasps)
    plan = ScriptedPlan(env)
    seen = []
    for g in (0, 1, 0):
        env.reset(seed=0, options={"grasp_index": g})
        plan.plan()
        n = int(plan.n_act[0])
        seen.append((plan.close_step[0].clone(), plan.twist_step[0, :n].clone()))
    fresh = ScriptedPlan(env)
    fresh.plan()
    env.close()
    assert sorted(plan._cache) == [0, 1]
    assert not torch.equal(seen[0][0], seen[1][0])  # the two grasps close differently
    assert torch.equal(seen[2][0], seen[0][0]) and torch.equal(seen[2][1], seen[0][1])
    n = int(fresh.n_act[0])
    assert torch.allclose(fresh.close_step[0], seen[0][0]) and torch.allclose(fresh.twist_step[0, :n], seen[0][1])
    assert seen[0][1].abs().sum() > 0  # a twist was planned


def test_holding_pads_squeeze_by_the_tasks_grip_and_the_actuating_pad_by_squeeze_m(objects, grasps, shadow):
    # Spray pressing: the pad on the pump head closes squeeze_m along its normal, the holding
    # pads the task's grip squeeze (ScriptParams.grip_squeeze); the plan's closing targets are
    # exactly the per-pad squeeze targets, and they differ from a uniform squeeze's.
    from dextog_dist.grasp.rules import actuating_fingers
    from dextog_dist.sim.agent import FINGER_DELTA_RAD
    from dextog_dist.sim.envs import make_env
    from dextog_dist.sim.lift import squeeze_targets
    from dextog_dist.sim.scripted import ScriptedPlan, ScriptParams

    obj = objects("spray_press", 0)
    env = make_env("spray_press", obj.folder, grasps[:1])
    env.reset(seed=0, options={"grasp_index": 0})
    goals = {}
    params = {"grip": ScriptParams(grip_squeeze=(("spray_press", 0.05),)), "uniform": ScriptParams(grip_squeeze=())}
    for name, p in params.items():
        plan = ScriptedPlan(env, p)
        plan.plan()
        goals[name] = grasps.qpos[0] + plan.close_step[0] * p.close * FINGER_DELTA_RAD
    env.close()
    fingers = actuating_fingers("spray_press", shadow, obj, grasps[:1])
    assert int(fingers.sum()) == 1
    want = squeeze_targets(shadow, grasps[:1], torch.where(fingers, 0.03, 0.05))[0]
    torch.testing.assert_close(goals["grip"], want, atol=1e-4, rtol=0)
    torch.testing.assert_close(goals["uniform"], squeeze_targets(shadow, grasps[:1], 0.03)[0], atol=1e-4, rtol=0)
    assert (goals["grip"] - goals["uniform"]).abs().max() > 0.05  # the holding fingers close further


def test_the_actuating_pad_closes_by_the_tasks_act_squeeze_and_presses_by_its_press(objects, grasps, shadow):
    """ScriptParams.act_squeeze / press name the actuating pad's closing squeeze and press per
    task: the plan's closing and pressing targets are the squeeze targets with those distances
    (the press along the button's travel), and the tasks not named keep squeeze_m and press_m."""
    from dextog_dist.grasp.rules import actuating_fingers
    from dextog_dist.sim.agent import FINGER_DELTA_RAD
    from dextog_dist.sim.envs import make_env
    from dextog_dist.sim.lift import squeeze_targets
    from dextog_dist.sim.scripted import ScriptedPlan, ScriptParams

    obj = objects("spray_press", 0)
    env = make_env("spray_press", obj.folder, grasps[:1])
    env.reset(seed=0, options={"grasp_index": 0})
    p = ScriptParams(grip_squeeze={}, act_squeeze={"spray_press": 0.01}, press={"spray_press": 0.04, "pen_press": 0.07})
    plan = ScriptedPlan(env, p)
    plan.plan()
    close = grasps.qpos[0] + plan.close_step[0] * p.close * FINGER_DELTA_RAD
    pressed = close + plan.press_step[0] * p.act * FINGER_DELTA_RAD
    env.close()
    fingers = actuating_fingers("spray_press", shadow, obj, grasps[:1])
    squeeze = torch.where(fingers, 0.01, 0.03)
    torch.testing.assert_close(close, squeeze_targets(shadow, grasps[:1], squeeze)[0], atol=1e-4, rtol=0)
    tips, _ = shadow.fingertips(shadow.link_poses(grasps[:1]))
    way = obj.joint_motion(tips)
    offset = torch.where(fingers[..., None], 0.04 * way, torch.zeros_like(way))
    torch.testing.assert_close(pressed, squeeze_targets(shadow, grasps[:1], squeeze, offset=offset)[0], atol=1e-4, rtol=0)
    assert p.press_for("spray_trigger") == p.press_m and p.act_squeeze_m("pen_press") == p.squeeze_m
    assert ScriptParams().press_for("pen_press") == 0.05  # the held pen's default (config.ScriptConfig)


def test_grip_squeeze_names_only_task_oriented_tasks():
    from dextog_dist.config import ConfigError, load_config
    from dextog_dist.sim.scripted import ScriptParams

    assert ScriptParams().grip_squeeze_m("spray_press") == 0.05
    assert ScriptParams().grip_squeeze_m("spray_trigger") == ScriptParams().squeeze_m
    assert ScriptParams(grip_squeeze=(("cap_twist", 0.04),)).grip_squeeze_m("cap_twist") == 0.04  # pairs too
    for bad in ((("lift_and_hold", 0.05),), (("spray_pres", 0.05),), (("spray_press", -0.01),)):
        with pytest.raises(ValueError, match="grip_squeeze"):
            ScriptParams(grip_squeeze=bad)
    # The script is the config's ppo.script section: YAML overrides replace the mapping whole.
    script = load_config(overrides=["ppo.script.grip_squeeze={cap_twist: 0.04}", "ppo.script.twist_rad=2.5"]).ppo.script
    assert script.grip_squeeze == {"cap_twist": 0.04} and script.twist_rad == 2.5
    assert script.grip_squeeze_m("spray_press") == script.squeeze_m
    for bad, what in (("grip_squeeze={lift_and_hold: 0.05}", "grip_squeeze"), ("press={pen: 0.05}", "press"),
                      ("act_squeeze={pen_press: 0.2}", "act_squeeze"), ("press_along=sideways", "press_along"),
                      ("close=0", "close"), ("squeeze_m=-0.01", "squeeze_m"), ("lfit=40", "lfit")):
        with pytest.raises(ConfigError, match=what):
            load_config(overrides=[f"ppo.script.{bad}"])


def _hand_ground_contacts(env) -> int:
    """Contact pairs between the hand's links and the ground in the env's scene now."""
    u = env.unwrapped
    ground = {b.entity for b in u.ground._bodies}
    hand = {link._objs[0].entity for link in u.agent.robot.links}
    n = 0
    for c in u.scene.px.get_contacts():
        ents = {b.entity for b in c.bodies}
        n += bool(ents & ground) and bool(ents & hand) and any(p.separation < 0 for p in c.points)
    return n


def test_a_held_objects_support_leaves_the_hand_alone(objects, shadow):
    """A pen starts held (tasks.Task.support): the open hand posed 3 cm into the ground beside
    it touches nothing; the same pose beside a bottle, which stands on a table, is in contact
    with the ground from the first step."""
    from dextog_dist.sim.envs import make_env

    pose = GraspPose.from_matrix(torch.eye(3)[None], torch.tensor([[0.3, 0.0, 0.0]]), torch.zeros(1, 22))
    low = float(shadow.lowest_z(shadow.link_poses(pose)).min())
    pose.trans[0, 2] -= low + 0.03
    seen = {}
    for family, task in (("pen", "pen_press"), ("bottle", "lift_and_hold")):
        env = make_env(task, objects(family, 0).folder, pose)
        env.reset(seed=0, options={"grasp_index": 0})
        env.step(torch.zeros(env.action_space.shape))
        seen[family] = _hand_ground_contacts(env)
        env.close()
    assert seen["pen"] == 0 and seen["bottle"] > 0


def test_scripted_verifier_presses_the_held_pen_from_a_pinch_and_not_with_an_open_hand(objects, shadow):
    """The held pen pinch (grasp.examples; its hand reaches 17 mm under the support's top, which
    only a held start allows) clicks the pen's button in the scripted pen press; the same wrist
    with the fingers open does nothing."""
    from dextog_dist.grasp.examples import pen_held_pinch
    from dextog_dist.sim.envs import make_env
    from dextog_dist.sim.scripted import scripted_episode

    pinch = pen_held_pinch()
    assert float(shadow.lowest_z(shadow.link_poses(pinch)).min()) < -0.01
    open_hand = GraspPose(trans=pinch.trans, rot6d=pinch.rot6d, qpos=torch.zeros(1, 22), batch_size=[1])
    env = make_env("pen_press", objects("pen", 0).folder, torch.cat([pinch, open_hand]))
    out = [scripted_episode(env, g) for g in (0, 1)]
    env.close()
    assert out[0]["success"] and out[0]["theta"] > 0.6 and out[0]["rise"] > 0.1
    assert not out[1]["success"] and out[1]["theta"] < 0.1
