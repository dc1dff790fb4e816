"""A TorchRL environment over DexTOG-v1 (ManiSkill), batched as the simulator is.

Batch size = the ManiSkill env's num_envs (1 per process on the CPU backend, where TorchRL's
ParallelEnv runs several processes; thousands in one process on physx_cuda). Keys:
``observation`` [B, obs], ``action`` [B, 28] in [-1, 1] (normalised delta targets), ``reward``
[B, 1], ``done`` / ``terminated`` / ``truncated`` [B, 1], and ``success`` [B, 1] (the task's
completion condition held at some step of the episode; by default episodes are not terminated
at success, see ``ignore_terminations``). ManiSkill does not auto-reset; TorchRL's resets (with a
``_reset`` mask for partial resets) go to ``env.reset(options={"env_idx": ...})``.

``base="scripted"``: the action is a residual on the scripted verifier's controller
(``sim.scripted.ScriptedPlan``, planned from each env's grasp at reset): the env steps with
clamp(scripted + action, -1, 1), and the observation gains the episode phase (step / horizon)
so the policy can tell the phases apart. A zero action then replays the scripted verifier, and
PPO learns the corrections that make a grasp complete its task (residual policy learning);
``base="none"`` leaves the policy the whole action.

How the residual enters (``residual``): "delta" adds the action to the scripted delta step, so
the drive targets move by the sum of every action so far: a bias of 0.05 on a finger drifts its
target 0.5 rad over an episode, and exploration noise is a random walk of the targets. That is
how PPO on this base ended below the scripted verifier it corrects
(docs/experiments/code-sim-physics.md#e-residual-delta). "offset" (the default) makes the action an offset of the
drive targets from the scripted path: targets = scripted targets + ``residual_scale`` x action
(in delta-action units: 1 = 1 cm of wrist, 0.1 rad of finger), so noise jitters the targets
about the path and a bias shifts them by a bounded amount. Each step executes the scripted
delta plus the change of offset, clamped to the controller's limits; what a clamp leaves out
is made up on the next steps (the env keeps the offset it has applied).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from dextog_dist.config import PPO_BASES, PPO_RESIDUALS


class RLTaskEnv(EnvBase):
    def __init__(self, task_id: str, object_folder, grasps, hand: str = "shadow", sim_backend: str = "physx_cpu",
                 num_envs: int = 1, device: str | torch.device = "cpu", base: str = "none", residual: str = "offset",
                 residual_scale: float = 1.0, script=None, **kwargs):
        from dextog_dist.sim.envs import make_env

        if base not in PPO_BASES:
            raise ValueError(f"unknown action base {base!r}; bases: {list(PPO_BASES)}")
        if residual not in PPO_RESIDUALS:
            raise ValueError(f"unknown residual {residual!r}; residuals: {list(PPO_RESIDUALS)}")
        if not residual_scale > 0:
            raise ValueError(f"residual_scale must be positive, got {residual_scale}")
        self.residual, self.residual_scale = residual, float(residual_scale)
        self._env = make_env(task_id, object_folder, grasps, hand=hand, sim_backend=sim_backend, num_envs=num_envs,
                             **kwargs)
        self._plan = None
        # ManiSkill ends an episode at success. With the paper's per-step rewards (lift and
        # joint progress every step) that cuts off future reward, so PPO learns to stop just
        # short of success: training runs whole horizons and ``success`` reports whether the
        # completion condition held at any step so far. Verification sets this False again
        # (an episode may end at success).
        self.ignore_terminations = True
        if base == "scripted":
            from dextog_dist.sim.scripted import ScriptedPlan

            self._plan = ScriptedPlan(self._env, script)  # script: ScriptParams (None: the defaults)
        n = num_envs
        super().__init__(device=device, batch_size=torch.Size([n]))
        obs_dim = self._env.observation_space.shape[-1] + (self._plan is not None)
        act_dim = self._env.action_space.shape[-1]
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, obs_dim), dtype=torch.float32, device=self.device),
            success=Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device), shape=(n,), device=self.device)
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(n, act_dim), dtype=torch.float32, device=self.device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=self.device)
        flag = lambda: Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device)  # noqa: E731
        self._ever = torch.zeros(n, dtype=torch.bool)
        self._applied = torch.zeros(n, act_dim)  # the residual offset applied so far ("offset")
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(n,), device=self.device)
        self._seed: int | None = None
        # Set to start the next reset from this grasp (verification walks the grasps in order).
        self.next_grasp_index: int | None = None
        self.next_start_jitter: tuple[float, float] | None = None  # (m, rad) for the next resets (verification)
        self.fresh_resets = False  # rebuild the scene at each reset (verification: see sim.envs)

    @property
    def unwrapped(self):
        return self._env.unwrapped

    def set_grasps(self, grasps) -> None:
        """Start later episodes from these grasps (see ``DexTogEnv.set_grasps``): a verifier
        keeps one env per object and task across calls."""
        self.unwrapped.set_grasps(grasps)
        if self._plan is not None:
            self._plan._cache.clear()

    @property
    def gym_env(self):
        """The wrapped ManiSkill gym env (the scripted controller steps it directly)."""
        return self._env

    def _out(self, obs, success, terminated, truncated, reward=None) -> TensorDict:
        n = self.batch_size[0]
        col = lambda x: torch.as_tensor(x, device=self.device).reshape(n, 1)  # noqa: E731
        obs = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(n, -1)
        if self._plan is not None:
            from dextog_dist.sim.envs import HORIZON

            obs = torch.cat([obs, col(self.unwrapped.elapsed_steps).float() / HORIZON], dim=-1)
        td = {"observation": obs,
              "success": col(success).bool(), "terminated": col(terminated).bool(), "truncated": col(truncated).bool()}
        td["done"] = td["terminated"] | td["truncated"]
        if reward is not None:
            td["reward"] = col(reward).float()
        return TensorDict(td, batch_size=self.batch_size, device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        options = {}
        if tensordict is not None and "_reset" in tensordict.keys():
            idx = torch.nonzero(tensordict["_reset"].reshape(-1)).squeeze(-1)
            if len(idx) < self.batch_size[0]:
                options["env_idx"] = idx
        if self.next_grasp_index is not None:
            options["grasp_index"] = self.next_grasp_index
        if self.next_start_jitter is not None:
            options["start_jitter"] = self.next_start_jitter
        if self.fresh_resets:
            options["reconfigure"] = True
        obs, info = self._env.reset(seed=self._seed, options=options)
        if self._plan is not None:
            self._plan.plan(options.get("env_idx"))
        self._seed = None  # later resets continue the episode RNG
        false = torch.zeros(self.batch_size[0], dtype=torch.bool)
        self._ever[options.get("env_idx", slice(None))] = False
        self._applied[options.get("env_idx", slice(None))] = 0.0
        self._ever |= torch.as_tensor(info.get("success", false)).reshape(-1).cpu().bool()
        return self._out(obs, self._ever.clone(), false, false)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict["action"].to(torch.float32)
        if self._plan is not None:
            base = self._plan.action(self.unwrapped.elapsed_steps).to(action)
            if self.residual == "delta":
                action = (base + action).clamp(-1.0, 1.0)
            else:
                applied = self._applied.to(action)
                action = (base + self.residual_scale * action - applied).clamp(-1.0, 1.0)
                self._applied = (applied + action - base).cpu()
        obs, reward, terminated, truncated, info = self._env.step(action)
        self._ever |= torch.as_tensor(info["success"]).reshape(-1).cpu().bool()
        if self.ignore_terminations:
            terminated = torch.zeros_like(torch.as_tensor(terminated))
        return self._out(obs, self._ever.clone(), terminated, truncated, reward)

    def _set_seed(self, seed: int | None):
        self._seed = seed
        return seed

    def close(self, *, raise_if_closed: bool = True):
        if not self.is_closed:
            self._env.close()
        super().close(raise_if_closed=raise_if_closed)


def ppo_env(task_id: str, object_folder, grasps, hand: str, ppo, **env_kw) -> RLTaskEnv:
    """The env a PPO policy trained with config ``ppo`` (a PPOConfig) acts in: its physics rate,
    action base and the scripted phases of that base (``ppo.script``). Verification must use the
    policy's own config, not the current one. ``env_kw`` go to the task env (e.g.
    ``random_placement``)."""
    return RLTaskEnv(task_id, object_folder, grasps, hand=hand, sim_freq=ppo.sim_freq,
                     solver_iterations=ppo.solver_iterations, max_depenetration_velocity=ppo.max_depenetration_velocity,
                     base=ppo.base, residual=ppo.residual, residual_scale=ppo.residual_scale, script=ppo.script, **env_kw)
