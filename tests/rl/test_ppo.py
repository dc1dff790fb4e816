"""A short PPO run on lift-and-hold raises the mean reward; the policy round-trips and verifies."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("mani_skill")


def test_short_ppo_run_raises_the_mean_reward(objects, tmp_path):
    from dextog_dist.config import PPOConfig
    from dextog_dist.grasp.pose import GraspPose
    from dextog_dist.rl.env import DexTogEnv
    from dextog_dist.rl.ppo import load_policy, train_ppo, verify
    from tests.sim.test_lift import _WRAP_Q, _WRAP_R, _WRAP_T

    wrap = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    folder = objects("bottle", 0).folder

    def make():  # 100 Hz physics keeps the test short; the policy need not hold the grasp here
        return DexTogEnv("lift_and_hold", folder, wrap, sim_freq=100)

    cfg = PPOConfig(lr=1e-3, frames_per_batch=500, total_frames=6000, minibatch=100, epochs=10, hidden=64, sim_freq=100)
    log = train_ppo(make, cfg, tmp_path, seed=0, progress=False)
    assert [r["frames"] for r in log] == list(range(500, 6001, 500))
    first = sum(r["mean_reward"] for r in log[:2]) / 2
    last = sum(r["mean_reward"] for r in log[-3:]) / 3
    # Untrained, the wrist drifts away from the bottle (drop penalty); trained, it stays closer.
    assert last > first + 0.15, (first, last)
    assert (tmp_path / "ppo_log.csv").read_text().startswith("frames,mean_reward")
    actor, critic, loaded_cfg = load_policy(tmp_path)
    assert loaded_cfg.hidden == 64
    env = make()
    out = verify(actor, env, seeds=1, max_steps=10)
    assert out["success"].shape == (1,) and torch.isfinite(out["return"]).all()
    env.close()
