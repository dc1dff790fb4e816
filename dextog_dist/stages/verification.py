"""The verification stage: each grasp's task success in DexTOG-v1, by a PPO policy of the task
(in the physics and action base it was trained with) or by the scripted controller."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from dextog_dist.config import PPOConfig

SUCCESS_SHARE = 0.5  # a grasp succeeds when at least this share of its episodes did


@lru_cache(maxsize=32)
def _policy(folder: str, stamp: float):
    from dextog_dist.rl.ppo import load_policy

    actor, _, pcfg = load_policy(folder)
    return actor, pcfg


def load_verifier_policy(folder: str | Path):
    """(actor, its PPOConfig) of a policy folder, loaded once per process while the file stays."""
    folder = Path(folder).resolve()
    weights = folder / "policy.safetensors"
    return _policy(str(folder), weights.stat().st_mtime if weights.is_file() else 0.0)


def verify(task: str, obj, cols: dict, hand: str, ppo: PPOConfig, policy: str | Path | None = None,
           seeds: int = 1, progress: bool = False) -> np.ndarray:
    """Success share (float32 per grasp of ``cols``, one object's columns) over ``seeds``
    episodes each: seed 0 starts at the grasp, later seeds from jittered starts. ``policy``: a
    PPO policy folder (None: the scripted controller with ``ppo.script``)."""
    from dextog_dist.rl.env import ppo_env

    actor, pcfg = (None, ppo) if policy is None else load_verifier_policy(policy)
    env = ppo_env(task, obj.folder, cols, hand, pcfg)
    try:
        if actor is None:
            from dextog_dist.sim.scripted import scripted_verify

            res = scripted_verify(env.gym_env, seeds=seeds, progress=progress, params=pcfg.script)
        else:
            from dextog_dist.rl.ppo import verify as policy_verify

            res = policy_verify(actor, env, seeds=seeds)
    finally:
        env.close()
    return res["success"].numpy().astype(np.float32)


def verdicts(share: np.ndarray, threshold: float = SUCCESS_SHARE) -> np.ndarray:
    """Success shares -> the int8 ``success`` column (1 / 0)."""
    return (np.asarray(share) >= threshold).astype(np.int8)
