"""A short PPO run on lift-and-hold raises the mean reward; the policy round-trips and verifies."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("mani_skill")


def test_short_ppo_run_raises_the_mean_reward(objects, tmp_path):
    from dextog_dist.config import PPOConfig
    from dextog_dist.pose import GraspPose
    from dextog_dist.rl.env import ppo_env
    from dextog_dist.rl.ppo import load_policy, train_ppo, verify
    from dextog_dist.sim.scripted import ScriptParams
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    wrap = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    folder = objects("bottle", 0).folder
    # A residual on the scripted base, added to its steps ("delta"), with a 2 cm squeeze and wide
    # exploration (init_std 0.2): the noise drops the bottle in many early episodes and training
    # learns to keep it through the lift. Measured 2026-12-22 (seed 0, 500-frame batches): mean
    # reward 16.0, 8.4, 9.6, 14.2, 19.3, 16.6. At init_std 0.1 the grasp holds from the first batch
    # (29.6), so a short run has nothing to raise; with a 0-1 cm squeeze it never holds (-1.1).
    cfg = PPOConfig(lr=1e-3, frames_per_batch=500, total_frames=3000, minibatch=100, epochs=10, hidden=64,
                    residual="delta", init_std=0.2, script=ScriptParams(squeeze_m=0.02))
    assert cfg.base == "scripted"
    # At the origin: placed at a random yaw, this grasp holds from the first batch and a short run
    # has nothing to raise (the loop's and bench_ppo's runs train on placed starts).
    log = train_ppo(lambda: ppo_env("lift_and_hold", folder, wrap, "shadow", cfg, random_placement=False), cfg, tmp_path,
                    seed=0, progress=False,
                    task="lift_and_hold", hand="shadow", objects=["bottle_000"])
    assert [r["frames"] for r in log] == list(range(500, 3001, 500))
    first = log[0]["mean_reward"]
    last = sum(r["mean_reward"] for r in log[-2:]) / 2
    assert last > first + 0.3, [r["mean_reward"] for r in log]
    assert (tmp_path / "ppo_log.csv").read_text().startswith("frames,mean_reward")
    actor, critic, loaded_cfg = load_policy(tmp_path)
    assert loaded_cfg.hidden == 64 and loaded_cfg.base == "scripted" and loaded_cfg.residual == "delta"
    assert loaded_cfg.script == cfg.script != ScriptParams()  # the base it was trained on, not today's default
    env = ppo_env("lift_and_hold", folder, wrap, "shadow", loaded_cfg)
    out = verify(actor, env, seeds=1)
    assert out["success"].tolist() == [1.0] and torch.isfinite(out["return"]).all()
    env.close()
    # A version-6 policy pressed with the uniform script; a version-5 policy ran PhysX's unbounded
    # depenetration; a version-4 one acted in 50-iteration physics; a version-3 one did not record its script (it gets the defaults); a version-2 one
    # added its residual to the scripted step; a version-1 policy (before the action base) acted alone.
    import json

    meta = json.loads((tmp_path / "policy.json").read_text())
    assert meta["version"] == 8 and meta["config"]["solver_iterations"] == cfg.solver_iterations != 50
    assert (meta["task"], meta["hand"], meta["objects"], meta["frames"]) == ("lift_and_hold", "shadow", ["bottle_000"], 3000)
    assert meta["config"]["max_depenetration_velocity"] == cfg.max_depenetration_velocity is not None
    # A version-6 policy's base pressed every task with squeeze_m and press_m, whatever today's
    # per-task defaults say.
    meta["version"] = 6
    for k in ("act_squeeze", "press"):
        meta["config"]["script"].pop(k)
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    old = load_policy(tmp_path)[2].script
    assert old.act_squeeze == {} and old.press == {} and old.squeeze_m == cfg.script.squeeze_m
    meta["version"] = 5
    meta["config"].pop("max_depenetration_velocity")
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    assert load_policy(tmp_path)[2].max_depenetration_velocity is None  # PhysX's unbounded default
    meta["version"] = 4
    meta["config"].pop("solver_iterations")
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    assert load_policy(tmp_path)[2].solver_iterations == 50
    meta["version"] = 3
    meta["config"].pop("script")
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    assert load_policy(tmp_path)[2].script == ScriptParams()
    meta["version"] = 2
    for k in ("residual", "residual_scale"):
        meta["config"].pop(k)
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    assert load_policy(tmp_path)[2].residual == "delta"  # not the default "offset"
    meta["version"] = 1
    meta["config"].pop("base")
    meta["config"].pop("init_std")
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    assert load_policy(tmp_path)[2].base == "none"


@pytest.mark.parametrize("workers", [1, 2])
def test_multi_object_ppo_collects_from_one_env_per_object(objects, tmp_path, workers):
    """Two bottles, one env each: batched in this process (SerialEnv) or in two processes
    (ParallelEnv); PPO runs over both and its log counts the frames of both."""
    import functools

    from torchrl.envs import ParallelEnv, SerialEnv
    from torchrl.envs.utils import check_env_specs

    from dextog_dist.config import PPOConfig
    from dextog_dist.pose import GraspPose
    from dextog_dist.rl.env import ppo_env
    from dextog_dist.rl.ppo import train_ppo, training_env
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    wrap = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    cfg = PPOConfig(frames_per_batch=100, total_frames=200, minibatch=50, epochs=1, hidden=32, workers=workers)
    makers = [functools.partial(ppo_env, "lift_and_hold", objects("bottle", k).folder, wrap, "shadow", cfg)
              for k in (0, 1)]
    env = training_env(makers, workers)
    try:
        assert isinstance(env, ParallelEnv if workers > 1 else SerialEnv) and env.batch_size == torch.Size([2, 1])
        check_env_specs(env)
    finally:
        env.close()
    log = train_ppo(makers, cfg, tmp_path, seed=0, progress=False)
    assert [r["frames"] for r in log] == [100, 200]
    with pytest.raises(ValueError, match="at least one"):
        training_env([], 1)


def test_a_policy_folder_whose_weights_are_not_its_own_is_refused(tmp_path):
    """policy.json carries its weights' hash: weights from another save (an interrupted one, a
    copied file) are refused by name rather than loaded under the wrong config."""
    import pytest

    from dextog_dist.config import PPOConfig
    from dextog_dist.errors import CheckpointError
    from dextog_dist.rl.ppo import build_policy, load_policy, save_policy

    cfg = PPOConfig(hidden=16)
    actor, critic = build_policy(5, 3, cfg.hidden, cfg.init_std)
    (tmp_path / "a").mkdir()
    save_policy(tmp_path / "a", actor, critic, cfg, 5, 3)
    loaded, _, lcfg = load_policy(tmp_path / "a")
    assert lcfg.hidden == 16
    other, other_c = build_policy(5, 3, cfg.hidden, cfg.init_std)
    with torch.no_grad():
        for p in other.parameters():
            p.add_(1.0)
    (tmp_path / "b").mkdir()
    save_policy(tmp_path / "b", other, other_c, cfg, 5, 3)
    (tmp_path / "a" / "policy.safetensors").write_bytes((tmp_path / "b" / "policy.safetensors").read_bytes())
    with pytest.raises(CheckpointError, match="not the weights policy.json describes"):
        load_policy(tmp_path / "a")
    (tmp_path / "a" / "policy.safetensors").unlink()
    with pytest.raises(CheckpointError, match="missing"):
        load_policy(tmp_path / "a")


def test_the_loop_refuses_a_policy_of_another_task_hand_or_format(tmp_path):
    from dextog_dist.config import PPOConfig
    from dextog_dist.errors import CheckpointError
    from dextog_dist.rl.ppo import build_policy, check_policy, load_trainer, save_policy

    cfg = PPOConfig(hidden=16)
    actor, critic = build_policy(5, 3, cfg.hidden, cfg.init_std)
    save_policy(tmp_path / "p", actor, critic, cfg, 5, 3, task="spray_press", hand="shadow", objects=["spray_press_000"],
                frames=1200)
    assert check_policy(tmp_path / "p", "spray_press", "shadow")["frames"] == 1200
    trainer = load_trainer(tmp_path / "p")
    assert trainer.frames == 1200 and (trainer.obs_dim, trainer.act_dim) == (5, 3)
    with pytest.raises(CheckpointError, match="task 'spray_press', not 'pen_press'"):
        check_policy(tmp_path / "p", "pen_press", "shadow")
    with pytest.raises(CheckpointError, match="hand 'shadow', not 'allegro'"):
        check_policy(tmp_path / "p", "spray_press", "allegro")
    import json

    meta = json.loads((tmp_path / "p" / "policy.json").read_text())
    (tmp_path / "p" / "policy.json").write_text(json.dumps({**meta, "version": 7}))
    with pytest.raises(CheckpointError, match="version 7 records no task"):
        check_policy(tmp_path / "p", "spray_press", "shadow")
    (tmp_path / "p" / "policy.json").write_text(json.dumps(meta))
    (tmp_path / "p" / "policy.safetensors").unlink()
    with pytest.raises(CheckpointError, match="policy.safetensors is missing"):
        check_policy(tmp_path / "p", "spray_press", "shadow")
    (tmp_path / "q").mkdir()
    with pytest.raises(CheckpointError, match="no policy.json"):
        check_policy(tmp_path / "q", "spray_press", "shadow")


def test_the_shipped_policies_load_and_are_where_the_loop_starts():
    from dextog_dist.config import load_config
    from dextog_dist.loop.roles import starting_policy
    from dextog_dist.models import shipped_policy
    from dextog_dist.rl.ppo import check_policy, load_policy
    from dextog_dist.tasks import TASKS

    for task in (t for t, spec in TASKS.items() if spec.task_oriented):
        folder = shipped_policy(task, "shadow")
        assert folder is not None, f"no shipped policy of {task}"
        meta = check_policy(folder, task, "shadow")  # this task, this hand, version 8, weights present
        assert meta["frames"] > 0 and meta["objects"]
        actor, critic, cfg = load_policy(folder)  # the weights are the ones policy.json describes
        assert cfg.base == "scripted" and sum(p.numel() for p in actor.parameters()) > 0
    assert shipped_policy("cap_twist", "allegro") is None  # trained for the Shadow hand only
    cfg = load_config(None, [])
    assert starting_policy(cfg, "pen_press") == str(shipped_policy("pen_press", "shadow"))
    assert starting_policy(load_config(None, ["loop.policies={pen_press: /x}"]), "pen_press") == "/x"
    assert starting_policy(load_config(None, ["loop.shipped_policies=false"]), "pen_press") is None
