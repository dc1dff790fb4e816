"""PPO for the DexTOG tasks with TorchRL's own parts: a Collector, GAE, ClipPPOLoss and a replay
buffer for the minibatches. The policy is goal-conditioned by construction: the observation
carries the starting grasp (``goal``), so one policy per task serves many grasps.

``PPOTrainer`` holds one task's policy, critic and optimiser and trains them for more frames at a
time (the loop's policy learner continues it every round); ``train_ppo`` runs a fresh one once.
Both log one CSV row per collected batch (frames, mean reward, mean return of the episodes that
ended, success rate of those episodes, losses) and save the actor and the critic (safetensors)
with the config, task, hand, objects and frames (policy.json version 8). ``verify`` runs the
deterministic policy from each grasp of the env's table, one episode per start seed.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn

from dextog_dist.config import PPOConfig
from dextog_dist.io import atomic_write_bytes, atomic_write_csv, atomic_write_text
from dextog_dist.sim.envs import SEED_JITTER_M, SEED_JITTER_RAD


def build_policy(obs_dim: int, act_dim: int, hidden: int = 256, init_scale: float = 0.3):
    """-> (actor: ProbabilisticActor with a TanhNormal in [-1, 1], critic: ValueOperator).
    The action scale starts at ``init_scale`` (a delta-target action of 1 moves the wrist 1 cm:
    the default unit scale shakes a held object loose before anything is learnt)."""
    from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator

    mlp = MLP(in_features=obs_dim, out_features=2 * act_dim, num_cells=[hidden, hidden], activation_class=nn.Tanh)
    # A near-zero last layer: the mean action starts at ~0 (on the scripted base: the scripted
    # verifier itself) and the scale at ``init_scale``, rather than a random offset per state.
    with torch.no_grad():
        mlp[-1].weight.mul_(0.01)
        mlp[-1].bias.zero_()
    net = nn.Sequential(mlp, NormalParamExtractor(scale_mapping=f"biased_softplus_{init_scale}"))
    actor = ProbabilisticActor(TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"]),
                               in_keys=["loc", "scale"], distribution_class=TanhNormal,
                               distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True)
    critic = ValueOperator(MLP(in_features=obs_dim, out_features=1, num_cells=[hidden, hidden],
                               activation_class=nn.Tanh), in_keys=["observation"])
    return actor, critic


def _episode_stats(batch) -> tuple[float, float, int]:
    """Mean return and success rate of the episodes that ended in a collected batch."""
    done = batch["next", "done"].reshape(-1)
    if not done.any():
        return float("nan"), float("nan"), 0
    ret = batch["next", "episode_reward"].reshape(-1)[done] if ("next", "episode_reward") in batch.keys(True) else None
    succ = batch["next", "success"].reshape(-1)[done].float()
    return (float(ret.mean()) if ret is not None else float("nan")), float(succ.mean()), int(done.sum())


def training_env(make_env, workers: int = 1):
    """The env PPO collects from. ``make_env``: one callable building a TorchRL env, or a list
    of them (one per object: multi-object PPO, one policy for the task over all of them). One
    env with ``workers`` 1 is built here; several are batched by TorchRL, in this process
    (SerialEnv, ``workers`` 1) or one process each (ParallelEnv, ``workers`` > 1: the CPU
    backend runs one ManiSkill env per process). A single callable with ``workers`` > 1 is
    replicated ``workers`` times."""
    from torchrl.envs import ParallelEnv, SerialEnv

    makers = list(make_env) if isinstance(make_env, (list, tuple)) else [make_env]
    if not makers:
        raise ValueError("training_env needs at least one env constructor")
    if len(makers) == 1 and workers <= 1:
        return makers[0]()
    if len(makers) == 1:
        makers = makers * workers
    return (ParallelEnv if workers > 1 else SerialEnv)(len(makers), makers)


POLICY_VERSION = 8


class PPOTrainer:
    """One task's PPO state (actor, critic, optimiser, frames trained) that can be trained on for
    more frames at a time, on envs that change between calls: the loop's policy learner continues
    it on each round's grasps; ``train_ppo`` runs it once. The networks are built at the first
    ``train`` from the env's specs unless given."""

    def __init__(self, cfg: PPOConfig, seed: int = 0, actor=None, critic=None, frames: int = 0):
        self.cfg, self.seed, self.actor, self.critic = cfg, seed, actor, critic
        self.frames = int(frames)
        self.round = -1  # the loop round it was last fitted for (the loop's policy learner)
        self.obs_dim = self.act_dim = None
        self._opt = self._loss = self._gae = None
        if actor is not None:
            self._build_loss()

    def _build_loss(self) -> None:
        from torchrl.objectives import ClipPPOLoss
        from torchrl.objectives.value import GAE

        cfg = self.cfg
        self._gae = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=self.critic, average_gae=True)
        self._loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=cfg.clip_epsilon, entropy_coeff=cfg.entropy_coeff,
                                 critic_coeff=cfg.critic_coeff, normalize_advantage=True)
        self._opt = torch.optim.Adam(self._loss.parameters(), lr=cfg.lr)

    def build(self, make_env) -> None:
        """The networks, seeded, from the specs of one env ``make_env`` builds (before any
        training: a fresh policy, whose mean action is ~0, can verify as it is)."""
        if self.actor is not None:
            return
        env = make_env()
        try:
            self.obs_dim, self.act_dim = env.observation_spec["observation"].shape[-1], env.action_spec.shape[-1]
        finally:
            env.close()
        with torch.random.fork_rng():
            torch.manual_seed(self.seed)
            self.actor, self.critic = build_policy(self.obs_dim, self.act_dim, self.cfg.hidden, self.cfg.init_std)
        self._build_loss()

    def train(self, make_env, frames: int, out: str | Path | None = None, progress: bool = True,
              log: list | None = None) -> list[dict]:
        """Collect and learn ``frames`` more frames on the env(s) ``make_env`` builds (see
        ``training_env``); appends one row per batch to ``log`` (returned), written to
        ``out/ppo_log.csv`` when ``out`` is given."""
        from torchrl.collectors import Collector
        from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
        from torchrl.envs import RewardSum, TransformedEnv
        from tqdm import tqdm

        cfg, log = self.cfg, ([] if log is None else log)
        torch.manual_seed(self.seed + self.frames)  # a continued run draws afresh, reproducibly
        env = TransformedEnv(training_env(make_env, cfg.workers), RewardSum())
        env.set_seed(self.seed + self.frames)
        obs_dim, act_dim = env.observation_spec["observation"].shape[-1], env.action_spec.shape[-1]
        if self.actor is None:  # as ``build`` makes them: the same seed, the same first policy
            with torch.random.fork_rng():
                torch.manual_seed(self.seed)
                self.actor, self.critic = build_policy(obs_dim, act_dim, cfg.hidden, cfg.init_std)
            self._build_loss()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        per_batch = min(cfg.frames_per_batch, frames)
        collector = Collector(env, self.actor, frames_per_batch=per_batch, total_frames=frames,
                              auto_register_policy_transforms=False)  # an MLP policy: no recurrent state to track
        buffer = ReplayBuffer(storage=LazyTensorStorage(per_batch), sampler=SamplerWithoutReplacement(),
                              batch_size=min(cfg.minibatch, per_batch))
        t0 = time.perf_counter()
        bar = tqdm(total=frames, desc="ppo", unit="frame", disable=not progress)
        try:
            for batch in collector:
                self.frames += batch.numel()
                mean_reward = float(batch["next", "reward"].mean())
                # The paper's reward gives returns of hundreds; the critic learns them scaled down
                # (its loss and gradients would otherwise swamp the actor's).
                batch["next", "reward"] = batch["next", "reward"] * cfg.reward_scale
                with torch.no_grad():
                    self._gae(batch)
                buffer.extend(batch.reshape(-1))
                losses = self._update(buffer, per_batch)
                collector.update_policy_weights_()
                ret, succ, n_ep = _episode_stats(batch)
                row = {"frames": self.frames, "mean_reward": mean_reward, "episodes": n_ep, "mean_return": ret,
                       "success_rate": succ, **losses, "seconds": round(time.perf_counter() - t0, 2)}
                log.append(row)
                if out is not None:
                    Path(out).mkdir(parents=True, exist_ok=True)
                    atomic_write_csv(Path(out) / "ppo_log.csv", log)
                bar.update(batch.numel())
                bar.set_postfix(R=f"{row['mean_reward']:.3f}", succ=f"{succ:.2f}")
        finally:
            bar.close()
            collector.shutdown()  # closes a batched env's workers itself
            env.close(raise_if_closed=False)
        return log

    def _update(self, buffer, per_batch: int) -> dict:
        cfg, losses = self.cfg, {}
        for _ in range(cfg.epochs):
            for _ in range(max(1, per_batch // cfg.minibatch)):
                ld = self._loss(buffer.sample())
                loss = ld["loss_objective"] + ld["loss_critic"] + ld["loss_entropy"]
                self._opt.zero_grad(set_to_none=True)
                loss.backward()
                for part in (self._loss.actor_network_params, self._loss.critic_network_params):  # apart
                    nn.utils.clip_grad_norm_(list(part.values(True, True)), cfg.grad_clip)
                self._opt.step()
                losses = {k: float(ld[k].detach()) for k in ("loss_objective", "loss_critic", "loss_entropy")}
        return losses

    def save(self, out: str | Path, task: str, hand: str, objects: list[str]) -> None:
        save_policy(Path(out), self.actor, self.critic, self.cfg, self.obs_dim, self.act_dim,
                    task=task, hand=hand, objects=objects, frames=self.frames, loop_round=self.round)


def train_ppo(make_env, cfg: PPOConfig, out: str | Path, seed: int = 0, progress: bool = True,
              task: str | None = None, hand: str | None = None, objects: list[str] = ()) -> list[dict]:
    """Train a fresh policy for ``cfg.total_frames`` on the env(s) ``make_env`` builds (see
    ``training_env``; ``cfg.workers`` processes) and save it to ``out``; returns the per-batch log."""
    trainer = PPOTrainer(cfg, seed)
    log = trainer.train(make_env, cfg.total_frames, out=out, progress=progress)
    trainer.save(out, task, hand, list(objects))
    return log


def save_policy(out: Path, actor, critic, cfg: PPOConfig, obs_dim: int, act_dim: int, task: str | None = None,
                hand: str | None = None, objects: list[str] = (), frames: int = 0, loop_round: int = -1) -> None:
    from safetensors.torch import save

    import hashlib

    tensors = {f"actor.{k}": v.contiguous() for k, v in actor.state_dict().items()}
    tensors.update({f"critic.{k}": v.contiguous() for k, v in critic.state_dict().items()})
    blob = save(tensors)
    # policy.json, written last, carries the weights' hash: a save cut off between the two
    # files leaves weights that the reader refuses instead of pairing them with another config.
    Path(out).mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(Path(out) / "policy.safetensors", blob)
    atomic_write_text(Path(out) / "policy.json", json.dumps(
        {"format": "dextog-policy", "version": POLICY_VERSION, "task": task, "hand": hand, "objects": list(objects),
         "frames": int(frames), "loop_round": int(loop_round), "obs_dim": obs_dim, "act_dim": act_dim, "config": dataclasses.asdict(cfg),
         "weights_sha256": hashlib.sha256(blob).hexdigest()}, indent=1))


def policy_meta(folder: str | Path) -> dict:
    """policy.json of a policy folder, checked (format, version), without loading the weights."""
    from dextog_dist.errors import CheckpointError
    from dextog_dist.io import read_document

    folder = Path(folder)
    if not (folder / "policy.json").is_file():
        raise CheckpointError(f"{folder}: not a policy folder (no policy.json)")
    meta = read_document(folder / "policy.json", CheckpointError, "dextog-policy", None, ("obs_dim", "act_dim", "config"))
    if meta.get("version") not in range(1, POLICY_VERSION + 1):
        raise CheckpointError(f"{folder / 'policy.json'}: version {meta.get('version')!r}; "
                              f"this reader reads 1 to {POLICY_VERSION}")
    return meta


def check_policy(folder: str | Path, task: str, hand: str) -> dict:
    """A policy folder the loop may start a task's PPO from: this format version (older ones
    record no task or hand), this task and hand, its weights present. -> its policy.json."""
    from dextog_dist.errors import CheckpointError

    meta = policy_meta(folder)
    where = Path(folder) / "policy.json"
    if meta["version"] < POLICY_VERSION:
        raise CheckpointError(f"{where}: format version {meta['version']} records no task or hand; "
                              f"retrain it with dextog rl train (version {POLICY_VERSION})")
    if meta.get("task") != task:
        raise CheckpointError(f"{where}: a policy of task {meta.get('task')!r}, not {task!r}")
    if meta.get("hand") != hand:
        raise CheckpointError(f"{where}: a policy of hand {meta.get('hand')!r}, not {hand!r}")
    if not (Path(folder) / "policy.safetensors").is_file():
        raise CheckpointError(f"{folder}: policy.safetensors is missing")
    return meta


def load_policy(folder: str | Path):
    from safetensors.torch import load_file

    from dextog_dist.config import _build
    from dextog_dist.errors import CheckpointError

    folder = Path(folder)
    meta = policy_meta(folder)
    # Version 1 policies predate the action base (they acted alone) and the init_std setting;
    # version 2 ones added their residual to the scripted step (residual "delta"); versions 1-3
    # did not record the scripted phases of their base (ppo.script): they get today's
    # defaults, which may not be the script they were trained on. Versions 1-4 acted in physics
    # with 50 solver position iterations (ppo.solver_iterations, new in version 5), versions 1-5
    # with PhysX's unbounded depenetration speed (ppo.max_depenetration_velocity, version 6).
    # Versions 4-6 recorded a script without per-task actuating squeezes and presses
    # (ppo.script.act_squeeze / press, version 7): every task pressed with squeeze_m and press_m.
    # Version 8 records the task, hand, objects and frames; versions 1-7 were trained with the
    # object always at the origin (no placement).
    conf = dict(meta["config"])
    if meta["version"] <= 6 and isinstance(conf.get("script"), dict):
        conf["script"] = {**conf["script"], "act_squeeze": {}, "press": {}}
    if meta["version"] <= 5:
        conf.update(max_depenetration_velocity=None)
    if meta["version"] <= 4:
        conf.update(solver_iterations=50)
    if meta["version"] == 1:
        conf.update(base="none", init_std=0.3)
    if meta["version"] <= 2:
        conf.update(residual="delta", residual_scale=1.0)
    cfg = _build(PPOConfig, conf, "ppo")
    actor, critic = build_policy(meta["obs_dim"], meta["act_dim"], cfg.hidden, cfg.init_std)
    weights = folder / "policy.safetensors"
    if not weights.is_file():
        raise CheckpointError(f"{folder}: policy.safetensors is missing")
    if "weights_sha256" in meta:  # policies saved before the hash was recorded are read as they are
        import hashlib

        if hashlib.sha256(weights.read_bytes()).hexdigest() != meta["weights_sha256"]:
            raise CheckpointError(f"{weights}: not the weights policy.json describes (an interrupted save?)")
    try:
        t = load_file(str(weights))
    except Exception as e:
        raise CheckpointError(f"{weights}: unreadable ({type(e).__name__}: {e})") from e
    actor.load_state_dict({k[6:]: v for k, v in t.items() if k.startswith("actor.")})
    critic.load_state_dict({k[7:]: v for k, v in t.items() if k.startswith("critic.")})
    return actor, critic, cfg


@torch.no_grad()
def verify(actor, env, seeds=1, max_steps: int = 100,
           jitter: tuple[float, float] | None = (SEED_JITTER_M, SEED_JITTER_RAD)) -> dict:
    """Deterministic rollouts from every grasp of the env's table, one per start seed
    (``seeds``: k for 0..k-1, or the seeds) -> per-grasp success share and mean return (env: a
    ``rl.env.RLTaskEnv`` with batch size 1). Each seed places the object and perturbs the start
    as ``sim.scripted.scripted_verify`` does."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from dextog_dist.sim.scripted import start_seeds

    seeds = start_seeds(seeds)
    n = len(env.unwrapped.grasp_table)
    success, returns = torch.zeros(n), torch.zeros(n)
    ignore, fresh = env.ignore_terminations, env.fresh_resets
    env.ignore_terminations = False  # an episode may end at success here
    env.fresh_resets = True  # each episode in a rebuilt scene: the verdict is the grasp's (sim.envs)
    try:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            for g in range(n):
                for s in seeds:
                    env.next_grasp_index = g
                    env.next_start_jitter = jitter
                    env.set_seed(s)
                    td = env.rollout(max_steps, policy=actor, break_when_any_done=True)
                    success[g] += float(td["next", "success"].any()) / len(seeds)
                    returns[g] += float(td["next", "reward"].sum()) / len(seeds)
    finally:
        env.next_grasp_index = env.next_start_jitter = None
        env.ignore_terminations, env.fresh_resets = ignore, fresh
    return {"success": success, "return": returns}


def load_trainer(folder: str | Path, seed: int = 0) -> PPOTrainer:
    """A saved policy as a trainer PPO can continue (its frames count on from the saved ones)."""
    actor, critic, cfg = load_policy(folder)
    meta = policy_meta(folder)
    trainer = PPOTrainer(cfg, seed, actor, critic, frames=int(meta.get("frames", 0)))
    trainer.round = int(meta.get("loop_round", -1))
    trainer.obs_dim, trainer.act_dim = int(meta["obs_dim"]), int(meta["act_dim"])
    return trainer


def actor_from_state(state: dict, obs_dim: int, act_dim: int, cfg: PPOConfig):
    """The actor network of a policy from its weights (what the loop's policy learner publishes)."""
    actor, _ = build_policy(obs_dim, act_dim, cfg.hidden, cfg.init_std)
    actor.load_state_dict(state)
    return actor.eval()
