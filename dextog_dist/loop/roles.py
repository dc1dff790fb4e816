"""The closed loop's roles as plain classes (no Ray): each holds its models, calls the one
implementation of its stage (``dextog_dist.stages``) and answers in columns
(``records.Columns``, cheap to serialise). The loop's entry point wraps them in Ray actors
(``actors/``); tests use them in-process.

* ``SynthesisRole``: analytic task-agnostic grasps (lift-tested) for an object;
* ``SamplerRole``: DexDiffu generation for (object, task): refinement, the task's rule, the
  collision filter;
* ``VerifierRole``: task success in DexTOG-v1 (PPO policies where configured, else scripted);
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

    def set_weights(self, version: int, state: dict) -> int:
        if version > self.version:
            self.model.load_state_dict(state)
            self.version = version
        return self.version

    def generate(self, object_id: str, task: str, n: int, seed: int = 0, text: str | None = None,
                 measure_q1: bool = False) -> tuple[dict, dict]:
        """n samples conditioned on ``text`` (default: a training phrasing of the task drawn
        with ``seed``), refined; returns the ones that pass the task's rule, are collision-free
        and, with ``loop.min_q1`` > 0, reach that Q1 (source amplified, unverified). Q1 is
        measured on them with ``measure_q1`` or ``loop.min_q1`` > 0."""
        from dextog_dist.language.templates import sample_descriptions
        from dextog_dist.stages import generate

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
    def __init__(self, cfg: Config, policies: dict[str, str] | None = None):
        self.cfg = cfg
        self.policies = dict(policies or {})
        self.objects = ObjectCache(cfg.loop.objects)

    def verify(self, object_id: str, task: str, cols: dict) -> np.ndarray:
        """Success (int8 per grasp) of the task from each grasp: the task's PPO policy when one
        is configured, otherwise the scripted controller."""
        from dextog_dist.stages import verdicts, verify

        share = verify(task, self.objects(object_id), cols, self.cfg.hand.name, self.cfg.ppo,
                       policy=self.policies.get(task))
        return verdicts(share)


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
