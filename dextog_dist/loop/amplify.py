"""Bootstrapped amplification (paper section IV.C.2): from the few rule-filtered grasps of a task,
train DexDiffu, sample many poses per object, refine them, keep those that pass the task's rule
(and are collision-free), add them to the training set, and repeat.

Logged per iteration (CSV, and returned): sampled, newly valid, total valid, and the diversity of
all valid grasps (mean variance and mean range of the joints normalised by their limits: the
paper's figures, 3 -> 519 valid, variance 5.6e-3 -> 6.8e-3 -> 6.4e-3, range 0.12 -> 0.42).
Each iteration is one round of the loop run in this process (``loop.rounds.local_round``: the
learner role's fit, the sampler role's generation, the same calls the Ray driver makes), with no
verifier. Training continues from the previous iteration's weights (the set only grows). Two additions
to the paper's loop, both optional: ``init`` starts from a trained DexDiffu (a model trained on
the task-agnostic grasps already places hands on objects; a few dozen rule grasps alone teach a
model from scratch little), and ``objects`` adds seen objects of the task's family to sample on,
so that the task's grasps spread beyond the objects the rule stage found some on. ``min_steps``
keeps each iteration's training from shrinking to a handful of one-step epochs. ``min_q1`` > 0
also requires force closure (Q1 at least that): the rule and the penetration check alone let in
grasps that touch the right part but hold nothing (on 2026-12-12: mean Q1 0.035 of amplified
spray-press grasps against ~0.15 of the analytic ones), and a model trained on them makes worse
task-agnostic grasps. The log's ``q1_new`` is the mean Q1 of each iteration's new valid grasps.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from pathlib import Path

from dextog_dist.config import Config
from dextog_dist.io import atomic_write_csv


def amplify(rule_dataset: str | Path, task_id: str, out: str | Path, cfg: Config, iterations: int = 3,
            samples: int = 10240, epochs: int = 50, texts_per_object: int = 4, progress: bool = True,
            init: str | Path | None = None, objects: list[str] = (), min_steps: int = 0,
            min_q1: float = 0.0, overwrite: bool = False) -> list[dict]:
    """Run the bootstrapping loop; write ``out``/amplify_log.csv, the checkpoint in
    ``out``/checkpoint and the valid grasps found (source amplified) as ``out``/dataset.
    ``objects``: ids or folders of more seen objects of the task's family to sample on. An
    ``out`` holding an earlier run is refused unless ``overwrite`` (its checkpoint is then
    replaced by the first iteration's)."""
    import torch
    from tqdm import tqdm

    from dextog_dist.dataset import read_dataset, write_dataset
    from dextog_dist.grasp.metrics import diversity
    from dextog_dist.hand.model import HandModel
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.language.templates import sample_descriptions
    from dextog_dist.loop.roles import LearnerRole, ObjectCache, SamplerRole
    from dextog_dist.loop.rounds import Job, local_round
    from dextog_dist.objects.library import UNSEEN_SEEDS, resolve_object
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.records import Columns, concat, n_rows, take
    from dextog_dist.tasks import get_task

    task = get_task(task_id)
    if not task.task_oriented:
        raise ValueError(f"task {task_id!r} has no rule: amplification needs a task-oriented task")
    if iterations <= 0 or samples <= 0 or epochs <= 0 or min_steps < 0 or not 0 <= min_q1 < 1:
        raise ValueError("iterations, samples and epochs must be positive, min_steps >= 0, min_q1 in [0, 1)")
    extra = [resolve_object(str(o)) for o in objects]  # a bad id fails here, before any training
    for o in extra:
        if o.family != task.family:
            raise ValueError(f"{o.id} is a {o.family}, not a {task.family}: task {task_id} has no part on it")
        if o.seed_in(UNSEEN_SEEDS):
            raise ValueError(f"{o.id} is an unseen benchmark object: amplifying onto it would train on it")
    out = Path(out)
    if not overwrite and any((out / name).exists() for name in ("checkpoint", "dataset", "amplify_log.csv")):
        raise ValueError(f"{out} holds an earlier amplification run; pass --overwrite to replace it")
    from dextog_dist.dataset import check_output

    check_output(Path(out) / "dataset", rule_dataset)
    ds = read_dataset(rule_dataset)
    hand = HandModel.from_config(cfg.hand)
    if ds.hand["name"] != hand.spec.name:
        raise ValueError(f"{rule_dataset}: grasps are for hand {ds.hand['name']!r}, the run uses {hand.spec.name!r}")
    train: dict[str, dict] = {}
    cache, split = ObjectCache(), {}
    for o in ds.objects:
        cols = ds.grasps(o["id"])
        if cols and (m := cols[Columns.TASK] == task_id).any():
            train[o["id"]] = take(cols, m)
            cache.add(ObjectModel.load(ds.object_folder(o["id"])))
            split[o["id"]] = o["split"]
    if not train:
        raise ValueError(f"{rule_dataset}: no grasps of task {task_id!r} to amplify")
    for o in extra:
        if o.id not in split:
            cache.add(o)
            split[o.id] = "seen"
    object_ids = list(split)
    out.mkdir(parents=True, exist_ok=True)
    if overwrite and (out / "checkpoint").exists():  # asked for: the first iteration starts afresh
        if not (out / "checkpoint" / "meta.json").is_file():
            raise ValueError(f"{out / 'checkpoint'} is not a checkpoint folder; --overwrite replaces only an "
                             "earlier amplification run's")
        shutil.rmtree(out / "checkpoint")
    run_cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, train_min_steps=min_steps, min_q1=min_q1))
    enc = TextEncoder.from_config(cfg.text)
    learner = LearnerRole(run_cfg, enc.dim, out / "checkpoint", init=init)
    sampler = SamplerRole(learner.cfg, enc.dim)  # the learner's network (an --init checkpoint's)
    learner.objects = sampler.objects = cache
    lo, hi = hand.joint_lower, hand.joint_upper

    def figures(it: int, sampled: int, new: int, q1_new: float, t0: float) -> dict:
        q = torch.as_tensor(concat(list(train.values()))[Columns.QPOS])
        div = {k: v for k, v in diversity(q, lo, hi).items() if k != "count"}
        return {"iteration": it, "sampled": sampled, "new_valid": new, "valid": sum(map(n_rows, train.values())),
                **div, "q1_new": q1_new, "seconds": round(time.perf_counter() - t0, 2)}

    t0 = time.perf_counter()
    first = sum(map(n_rows, train.values()))
    log = [figures(0, 0, first, float("nan"), t0)]
    found: dict[str, list[dict]] = {oid: [] for oid in object_ids}
    per_object = max(1, samples // len(object_ids))
    for it in tqdm(range(1, iterations + 1), desc=f"amplify {task_id}", unit="iter", disable=not progress):
        jobs = []
        for oi, oid in enumerate(object_ids):
            texts = sample_descriptions(task_id, texts_per_object, seed=cfg.seed + 97 * it + oi)
            for k, text in enumerate(texts):
                n = per_object // len(texts) + (1 if k < per_object % len(texts) else 0)
                if n:
                    jobs.append(Job(oid, task_id, n, seed=cfg.seed + 1000 * it + len(jobs), text=text))
        row, new = local_round(learner, sampler, train, jobs, epochs, cfg.seed + it, measure_q1=True)
        kept = [c for parts in new.values() for c in parts]
        for oid, parts in new.items():
            train[oid] = concat([train.get(oid, {}), *parts])
            found[oid] += parts
        n_new = sum(map(n_rows, kept))
        q1_new = float(concat(kept)[Columns.Q1].mean()) if n_new else float("nan")
        log.append(figures(it, row["sampled"], n_new, q1_new, t0))
        atomic_write_csv(out / "amplify_log.csv", log)
    grasps = {oid: concat(parts) for oid, parts in found.items() if parts}
    write_dataset(out / "dataset", hand, [(cache(o), split[o]) for o in object_ids], grasps, [task_id],
                  overwrite=True)
    return log
