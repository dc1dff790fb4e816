"""The closed loop's roles as plain classes (no Ray): each one holds its models and answers in
dataset-v1 columns (dicts of numpy arrays, cheap to serialise). ``actors/`` wraps them in Ray
actors; tests use them in-process.

* ``Synthesiser``: analytic task-agnostic grasps (lift-filtered) for an object;
* ``Sampler``: DexDiffu generation for (object, task), refinement, the task's rule;
* ``Verifier``: the scripted verifier in DexTOG-v1 (PPO policies when given);
* ``Learner``: fine-tunes DexDiffu on the store's grasps, publishes (version, weights).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dextog_dist.config import Config


def _columns(rec) -> dict[str, np.ndarray]:
    from dextog_dist.dataset import records_to_arrays

    return records_to_arrays(rec)


class _Objects:
    """Object models by id: generated ids (bottle_003) resolve through the generator cache;
    imported ones (``loop.objects`` folders, already validated by the driver) by their id."""

    def __init__(self, folders=()):
        from dextog_dist.objects.model import ObjectModel
        from dextog_dist.objects.validate import import_object

        self._cache: dict = {}
        for f in folders:  # import_object is idempotent: the cached copy is found by content hash
            obj = ObjectModel.load(import_object(f))
            self._cache[obj.id] = obj

    def __call__(self, object_id: str):
        from dextog_dist.objects.library import resolve_object

        if object_id not in self._cache:
            self._cache[object_id] = resolve_object(object_id)
        return self._cache[object_id]


class Synthesiser:
    def __init__(self, cfg: Config):
        from dextog_dist.hand.model import HandModel

        self.cfg = cfg
        self.hand = HandModel.from_config(cfg.hand)
        self.objects = _Objects(cfg.loop.objects)

    def synthesize(self, object_id: str, n: int, seed: int = 0, task: str | None = None) -> tuple[dict, dict]:
        """Analytic task-agnostic grasps, or task-guided seeds of ``task`` (source rule)."""
        from dextog_dist.grasp.synthesis import synthesize_object

        obj = self.objects(object_id)
        rec, _, counts = synthesize_object(self.hand, obj, n, self.cfg.synthesis, seed=seed, progress=False,
                                           lift=self.cfg.lift if self.cfg.synthesis.lift_filter else None, task=task)
        return ({} if rec is None else _columns(rec)), counts


class Sampler:
    def __init__(self, cfg: Config, text_dim: int):
        from dextog_dist.diffusion.model import DexDiffu
        from dextog_dist.hand.model import HandModel
        from dextog_dist.language.encoder import TextEncoder

        self.cfg = cfg
        self.hand = HandModel.from_config(cfg.hand)
        self.model = DexDiffu(self.hand, cfg.diffusion, text_dim).eval()
        self.encoder = TextEncoder.from_config(cfg.text)
        self.objects = _Objects(cfg.loop.objects)
        self.version = -1

    def set_weights(self, version: int, state: dict) -> int:
        if version > self.version:
            self.model.load_state_dict(state)
            self.version = version
        return self.version

    def generate(self, object_id: str, task_id: str, n: int, seed: int = 0) -> tuple[dict, dict]:
        """n samples conditioned on a training phrasing of the task, refined; returns the ones
        that pass the task's rule and are collision-free (source amplified, unverified)."""
        from dextog_dist.diffusion.refine import refine
        from dextog_dist.grasp.metrics import COLLISION_FREE_CM, penetration_depth_cm
        from dextog_dist.grasp.rules import rule_pass
        from dextog_dist.language.templates import sample_descriptions
        from dextog_dist.records import GraspRecord, Provenance

        d = self.cfg.diffusion
        obj = self.objects(object_id)
        text = sample_descriptions(task_id, 1, seed=seed)[0]
        g = torch.Generator().manual_seed(seed)
        cloud = obj.surface_points(0.0, d.object_points, seed=seed)[0][0]
        pose = self.model.sample(cloud, n, self.encoder.encode([text])[0], generator=g)
        pose, _ = refine(self.hand, obj, pose, d, measure=False, task=task_id, rules=self.cfg.rules)
        with torch.no_grad():
            ok = rule_pass(task_id, self.hand, obj, pose, 0.0, self.cfg.rules)
            pen = penetration_depth_cm(self.hand, self.hand.link_poses(pose), obj, 0.0)
            ok &= pen < COLLISION_FREE_CM
        stats = {"sampled": n, "kept": int(ok.sum()), "version": self.version}
        if not ok.any():
            return {}, stats
        rec = GraspRecord.create(pose[ok], hand=self.hand.spec.name, object_id=object_id, task_id=task_id, text=text,
                                 source=Provenance.AMPLIFIED, model_version=self.version)
        return _columns(rec.with_metric("penetration_cm", pen[ok])), stats


class Verifier:
    def __init__(self, cfg: Config, policies: dict[str, str] | None = None):
        self.cfg = cfg
        self.policies = policies or {}
        self.objects = _Objects(cfg.loop.objects)

    def verify(self, object_id: str, task_id: str, cols: dict) -> np.ndarray:
        """Success (int8 per grasp) of the task from each grasp: PPO policy of the task when
        one is configured, otherwise the scripted verifier."""
        from dextog_dist.rl.env import ppo_env

        obj = self.objects(object_id)
        actor, pcfg = None, self.cfg.ppo
        if task_id in self.policies:
            from dextog_dist.rl.ppo import load_policy

            actor, _, pcfg = load_policy(self.policies[task_id])  # the policy's own physics and action base
        env = ppo_env(task_id, obj.folder, cols, self.cfg.hand.name, pcfg)
        try:
            if actor is not None:
                from dextog_dist.rl.ppo import verify

                res = verify(actor, env)
            else:
                from dextog_dist.sim.scripted import scripted_verify

                res = scripted_verify(env._env, params=pcfg.script)
        finally:
            env.close()
        return (res["success"] >= 0.5).numpy().astype(np.int8)


class Learner:
    def __init__(self, cfg: Config, text_dim: int, out: str | Path):
        from dextog_dist.diffusion.model import DexDiffu
        from dextog_dist.hand.model import HandModel
        from dextog_dist.language.encoder import TextEncoder

        self.cfg = cfg
        self.hand = HandModel.from_config(cfg.hand)
        self.model = DexDiffu(self.hand, cfg.diffusion, text_dim)
        self.encoder = TextEncoder.from_config(cfg.text)
        self.objects = _Objects(cfg.loop.objects)
        self.out = Path(out)
        self.version = 0
        self.epochs_done = 0
        if (self.out / "meta.json").is_file():  # resuming a run: continue from its checkpoint
            from dextog_dist.diffusion.train import read_meta

            meta = read_meta(self.out)
            self.epochs_done = self.version = int(meta["epoch"])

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
