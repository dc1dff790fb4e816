"""The closed loop's roles as plain classes (no Ray): each holds its models, calls the one
implementation of its stage (``dextog_dist.stages``) and answers in columns
(``records.Columns``, cheap to serialise). The loop's entry point wraps them in Ray actors
(``actors/``); tests use them in-process.

* ``SynthesisRole``: analytic task-agnostic grasps (lift-tested) for an object;
* ``SamplerRole``: DexDiffu generation for (object, task): refinement, the task's rule, the
  collision filter;
* ``VerifierRole``: task success in DexTOG-v1 by the task's current PPO policy (and the scripted
  controller on the same starts);
* ``PolicyLearnerRole``: continues each task's PPO policy on the round's grasps, publishes
  (version, weights);
* ``LearnerRole``: fine-tunes DexDiffu on the store's grasps, publishes (version, weights).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dextog_dist.config import Config
from dextog_dist.records import Provenance, to_columns


class ObjectCache:
    """Object models by id: generated ids (bottle_003) resolve through the generator cache;
    imported ones (``loop.objects`` folders, already validated by the driver) by their id."""

    def __init__(self, folders=()):
        from dextog_dist.objects.model import ObjectModel
        from dextog_dist.objects.validate import import_object

        self._cache: dict = {}
        for f in folders:  # import_object is idempotent: the cached copy is found by content hash
            obj = ObjectModel.load(import_object(f))
            self._cache[obj.id] = obj

    def add(self, obj) -> None:
        """Make an already loaded object (a dataset's copy) answer to its id."""
        self._cache[obj.id] = obj

    def __call__(self, object_id: str):
        from dextog_dist.objects.library import resolve_object

        if object_id not in self._cache:
            self._cache[object_id] = resolve_object(object_id)
        return self._cache[object_id]


class SynthesisRole:
    def __init__(self, cfg: Config):
        from dextog_dist.hand.model import HandModel

        self.cfg = cfg
        self.hand = HandModel.from_config(cfg.hand)
        self.objects = ObjectCache(cfg.loop.objects)

    def synthesize(self, object_id: str, n: int, seed: int = 0, task: str | None = None) -> tuple[dict, dict]:
        """Analytic task-agnostic grasps, or task-guided seeds of ``task`` (source rule)."""
        from dextog_dist.stages import synthesize

        out = synthesize(self.hand, self.objects(object_id), n, self.cfg, seed=seed, task=task)
        return ({} if out.record is None else to_columns(out.record)), out.counts


class SamplerRole:
    def __init__(self, cfg: Config, text_dim: int):
        from dextog_dist.diffusion.model import DexDiffu
        from dextog_dist.hand.model import HandModel
        from dextog_dist.language.encoder import TextEncoder

        self.cfg = cfg
        self.hand = HandModel.from_config(cfg.hand)
        self.model = DexDiffu(self.hand, cfg.diffusion, text_dim).eval()
        self.encoder = TextEncoder.from_config(cfg.text)
        self.objects = ObjectCache(cfg.loop.objects)
        self.version = -1

    def set_weights(self, published: tuple[int, dict]) -> int:
        """Load (version, weights) unless this version or a later one is loaded already."""
        version, state = published
        if version > self.version:
            self.model.load_state_dict(state)
            self.version = version
        return self.version

    def generate(self, object_id: str, task: str, n: int, seed: int = 0, text: str | None = None,
                 measure_q1: bool = False, weights: tuple[int, dict] | None = None) -> tuple[dict, dict]:
        """n samples conditioned on ``text`` (default: a training phrasing of the task drawn
        with ``seed``), refined; returns the ones that pass the task's rule, are collision-free
        and, with ``loop.min_q1`` > 0, reach that Q1 (source amplified, unverified). Q1 is
        measured on them with ``measure_q1`` or ``loop.min_q1`` > 0. ``weights``: the latest
        published (version, weights), loaded first if newer."""
        from dextog_dist.language.templates import sample_descriptions
        from dextog_dist.stages import generate

        if weights is not None:
            self.set_weights(weights)
        obj = self.objects(object_id)
        text = text or sample_descriptions(task, 1, seed=seed)[0]
        min_q1 = self.cfg.loop.min_q1
        out = generate(self.model, self.hand, obj, self.cfg, n, text, self.encoder, task=task, seed=seed,
                       measure_q1="kept" if measure_q1 or min_q1 > 0 else "none")
        keep = out.keep & (out.q1 >= min_q1) if min_q1 > 0 else out.keep
        stats = {"sampled": n, "kept": int(keep.sum()), "version": self.version}
        if not keep.any():
            return {}, stats
        return to_columns(out.records(self.hand, obj, Provenance.AMPLIFIED, keep, self.version)), stats


class VerifierRole:
    """Verdicts of the loop's candidates: each grasp's success share over the run's labelling
    starts (``verify.label_seeds``), by the task's current PPO policy (the policy learner's
    published weights, which every call carries) with ``loop.verifier`` "ppo", else the scripted controller;
    with ``loop.scripted_column`` the scripted controller also runs on the same starts (the
    report's column). One env per object and task is kept across calls."""

    def __init__(self, cfg: Config):
        from dextog_dist.stages.verification import EnvCache

        self.cfg = cfg
        self.objects = ObjectCache(cfg.loop.objects)
        self.envs = EnvCache()
        self.policies: dict[str, tuple[int, object, object]] = {}  # task -> (version, actor, PPOConfig)

    def set_policy(self, task: str, policy: dict) -> int:
        """Load a task's published policy (``PolicyLearnerRole.current``) unless this version or
        a later one is loaded already."""
        from dextog_dist.rl.ppo import actor_from_state

        version = policy["version"]
        if task not in self.policies or version > self.policies[task][0]:
            actor = actor_from_state(policy["state"], policy["obs_dim"], policy["act_dim"], policy["config"])
            self.policies[task] = (version, actor, policy["config"])
        return self.policies[task][0]

    def verify(self, object_id: str, task: str, cols: dict, policy: dict | None = None) -> dict:
        """-> the verdict columns (success, share, start_seed, policy) and ``scripted_share``
        (NaN where the scripted column is off). ``policy``: the task's latest published one,
        loaded first if newer."""
        if policy is not None:
            self.set_policy(task, policy)
        from dextog_dist.records import Columns as C
        from dextog_dist.stages import verify
        from dextog_dist.stages.verification import verdict_columns

        cfg, obj = self.cfg, self.objects(object_id)
        seeds = cfg.verify.label_seeds(cfg.seed * cfg.verify.starts)
        kw = dict(seeds=seeds, jitter=cfg.verify.jitter, envs=self.envs)
        use_ppo = cfg.loop.verifier == "ppo"
        if use_ppo and task not in self.policies:
            raise RuntimeError(f"verifier: no policy of {task!r} was published before its candidates")
        scripted = None
        if not use_ppo or cfg.loop.scripted_column:
            scripted = verify(task, obj, cols, cfg.hand.name, cfg.ppo, policy=None, **kw)
        if use_ppo:
            version, actor, pcfg = self.policies[task]
            share = verify(task, obj, cols, cfg.hand.name, cfg.ppo, policy=(actor, pcfg), **kw)
        else:
            version, share = C.SCRIPTED, scripted
        out = verdict_columns(share, seeds, version, cfg.verify.threshold)
        out["scripted_share"] = (scripted if scripted is not None else np.full(len(share), np.nan)).astype(np.float32)
        return out


def starting_policy(cfg: Config, task: str) -> str | None:
    """The policy folder a run's PPO of ``task`` starts from: ``loop.policies`` where it names
    one, else the shipped one (``loop.shipped_policies``), else None (a fresh policy)."""
    from dextog_dist.models import shipped_policy

    given = cfg.loop.policies.get(task)
    if given is None and cfg.loop.shipped_policies:
        given = shipped_policy(task, cfg.hand.name)
    return None if given is None else str(given)


class PolicyLearnerRole:
    """The tasks' PPO policies: continued by PPO on each round's grasps of the task
    (``loop.ppo_frames_per_round``), saved under ``out/<task>`` (policy.json version 8) and
    published as (version = frames trained, actor weights). Starts from ``starting_policy``; a
    policy saved in ``out`` is continued instead (a resumed run)."""

    def __init__(self, cfg: Config, out: str | Path):
        from dextog_dist.rl.ppo import PPOTrainer, load_trainer

        self.cfg, self.out = cfg, Path(out)
        self.objects = ObjectCache(cfg.loop.objects)
        self.trainers = {}
        for task in cfg.loop.tasks:
            saved, given = self.out / task, starting_policy(cfg, task)
            if (saved / "policy.json").is_file():
                self.trainers[task] = load_trainer(saved, cfg.seed)
            elif given:
                self.trainers[task] = load_trainer(given, cfg.seed)
                self.trainers[task].round = -1  # fitted in another run: this run's rounds start afresh
            else:
                self.trainers[task] = PPOTrainer(cfg.ppo, cfg.seed)

    def fit(self, task: str, cols_by_object: dict[str, dict], frames: int, round_: int = 0) -> dict:
        """``frames`` more PPO frames on these grasps (one env per object) unless the task's
        policy was fitted for round ``round_`` already; -> the published policy (``current``),
        the batches' log and the frames trained by this call."""
        import functools

        from dextog_dist.rl.env import ppo_env

        trainer = self.trainers[task]
        before = trainer.frames
        oids = sorted(cols_by_object)
        makers = [functools.partial(ppo_env, task, self.objects(oid).folder, cols_by_object[oid], self.cfg.hand.name,
                                    trainer.cfg) for oid in oids]
        log = []
        if trainer.round < round_ and frames > 0 and makers:
            log = trainer.train(makers, frames, out=self.out / task, progress=False)
        if trainer.actor is None:  # not trained yet: the networks from one env's specs
            if not makers:
                raise RuntimeError(f"policy learner: no grasps of {task!r} to build its policy on")
            trainer.build(makers[0])
        if trainer.round < round_:
            trainer.round = round_
            trainer.save(self.out / task, task, self.cfg.hand.name, oids)
        return {**self.current(task), "log": log, "trained": trainer.frames - before}

    def current(self, task: str) -> dict:
        """The task's policy as it stands: version (frames trained), actor weights, dims, config."""
        t = self.trainers[task]
        return {"version": t.frames, "state": {k: v.detach().clone() for k, v in t.actor.state_dict().items()},
                "obs_dim": t.obs_dim, "act_dim": t.act_dim, "config": t.cfg}


class LearnerRole:
    """``init``: a DexDiffu checkpoint to start from (its networks, this run's training settings;
    ``cfg`` then reports the network the samplers must build). A checkpoint in ``out`` is
    continued instead (a resumed run)."""

    def __init__(self, cfg: Config, text_dim: int, out: str | Path, init: str | Path | None = None):
        import dataclasses

        from dextog_dist.diffusion.model import DexDiffu
        from dextog_dist.diffusion.train import init_model
        from dextog_dist.hand.model import HandModel
        from dextog_dist.language.encoder import TextEncoder

        self.hand = HandModel.from_config(cfg.hand)
        if init is not None:
            self.model, d = init_model(init, self.hand, cfg.diffusion, "dexdiffu", cfg.text.encoder, text_dim)
            cfg = dataclasses.replace(cfg, diffusion=d)
        else:
            # Seeded: a fresh process's global RNG is not, and the run's first weights (so all it
            # samples) would differ from one run, or one restart, to the next.
            with torch.random.fork_rng():
                torch.manual_seed(cfg.seed)
                self.model = DexDiffu(self.hand, cfg.diffusion, text_dim)
        self.cfg = cfg
        self.encoder = TextEncoder.from_config(cfg.text)
        self.objects = ObjectCache(cfg.loop.objects)
        self.out = Path(out)
        self.version = 0
        self.epochs_done = 0
        if (self.out / "meta.json").is_file():  # resuming a run: continue from its checkpoint
            from dextog_dist.diffusion.train import load_weights, read_meta

            meta = read_meta(self.out)
            self.epochs_done = self.version = int(meta["epoch"])
            self.model.load_state_dict(load_weights(self.out, meta))

    def current(self) -> tuple[int, dict]:
        """(version, weights) as they stand: a restarted learner's are its checkpoint's."""
        return self.version, {k: v.detach().clone() for k, v in self.model.state_dict().items()}

    def fit(self, cols_by_object: dict[str, dict], epochs: int, seed: int = 0) -> tuple[int, dict, dict]:
        """Continue training on these grasps for ``epochs``; returns (version, weights, stats)."""
        from dextog_dist.diffusion.data import training_set_from_columns
        from dextog_dist.diffusion.train import epochs_for, train

        d = self.cfg.diffusion
        objects = {oid: self.objects(oid) for oid in cols_by_object}
        data = training_set_from_columns(cols_by_object, objects, self.encoder, d.object_points, d.object_clouds)
        resume = (self.out / "meta.json").is_file()
        self.epochs_done += epochs_for(len(data), d.batch, epochs, self.cfg.loop.train_min_steps)
        stats = train(self.model, data, d, self.out, kind="dexdiffu", text_encoder=self.cfg.text.encoder,
                      resume=resume, seed=seed, progress=False, epochs=self.epochs_done)
        self.version = self.epochs_done  # weights version = epochs trained (monotonic across resumes)
        return self.version, {k: v.detach().clone() for k, v in self.model.state_dict().items()}, \
            {**stats, "grasps": len(data)}
