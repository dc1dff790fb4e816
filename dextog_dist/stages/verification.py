"""The verification stage: each grasp's task success in DexTOG-v1, by a PPO policy of the task
(in the physics and action base it was trained with) or by the scripted controller.

A verdict is a success share over k episodes, one per start seed: each seed places the object
by the task's rule and jitters the hand's start (``sim.envs``), so a label does not hinge on one
marginal run. Labels use ``VerifyConfig.label_seeds``; figures that judge labelled grasps use
``VerifyConfig.held_out_seeds``, which no label uses.
"""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from dextog_dist.config import PPOConfig, VerifyConfig
from dextog_dist.records import Columns as C

SUCCESS_SHARE = VerifyConfig.threshold  # a grasp succeeds when at least this share of its episodes did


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


class EnvCache:
    """DexTOG-v1 envs by (object, task, physics and action base), kept across calls: a verifier
    builds one env per object and task and hands it each call's grasps (``set_grasps``)."""

    def __init__(self):
        self._envs: dict = {}

    def get(self, task: str, obj, cols: dict, hand: str, pcfg: PPOConfig):
        from dextog_dist.rl.env import ppo_env

        key = (str(obj.folder), task, hand, json.dumps(dataclasses.asdict(pcfg), sort_keys=True, default=str))
        env = self._envs.get(key)
        if env is None:
            env = self._envs[key] = ppo_env(task, obj.folder, cols, hand, pcfg)
        else:
            env.set_grasps(cols)
        return env

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


def verify(task: str, obj, cols: dict, hand: str, ppo: PPOConfig, policy=None, seeds=1,
           jitter: tuple[float, float] | None = VerifyConfig().jitter, envs: EnvCache | None = None,
           progress: bool = False) -> np.ndarray:
    """Success share (float32 per grasp of ``cols``, one object's columns) over one episode per
    start seed (``seeds``: k for 0..k-1, or the seeds). ``policy``: None (the scripted controller
    with ``ppo.script``), a PPO policy folder, or a loaded (actor, its PPOConfig). ``envs``: keep
    the env for later calls (else it is closed here)."""
    if policy is None:
        actor, pcfg = None, ppo
    elif isinstance(policy, (str, Path)):
        actor, pcfg = load_verifier_policy(policy)
    else:
        actor, pcfg = policy
    own = envs is None
    envs = EnvCache() if own else envs
    env = envs.get(task, obj, cols, hand, pcfg)
    try:
        if actor is None:
            from dextog_dist.sim.scripted import scripted_verify

            res = scripted_verify(env.gym_env, seeds=seeds, progress=progress, params=pcfg.script, jitter=jitter)
        else:
            from dextog_dist.rl.ppo import verify as policy_verify

            res = policy_verify(actor, env, seeds=seeds, jitter=jitter)
    finally:
        if own:
            envs.close()
    return res["success"].numpy().astype(np.float32)


def verdicts(share: np.ndarray, threshold: float = SUCCESS_SHARE) -> np.ndarray:
    """Success shares -> the int8 ``success`` column (1 / 0)."""
    return (np.asarray(share) >= threshold).astype(np.int8)


def verdict_columns(share: np.ndarray, seeds: list[int], policy_version: int, threshold: float) -> dict:
    """The columns a verification writes: success, share, start_seed (the first of consecutive
    ``seeds``), policy (``Columns.SCRIPTED`` or the PPO policy's version)."""
    share = np.asarray(share, dtype=np.float32)
    n = len(share)
    if list(seeds) != list(range(seeds[0], seeds[0] + len(seeds))):
        raise ValueError(f"a stored verdict needs consecutive start seeds, got {seeds}")
    return {C.SUCCESS: verdicts(share, threshold), C.SHARE: share,
            C.START_SEED: np.full(n, seeds[0], dtype=np.int64), C.POLICY: np.full(n, policy_version, dtype=np.int64)}
