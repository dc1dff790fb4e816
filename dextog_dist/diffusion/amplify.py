"""Bootstrapped amplification (paper section IV.C.2): from the few rule-filtered grasps of a task,
train DexDiffu, sample many poses per object, refine them, keep those that pass the task's rule
(and are collision-free), add them to the training set, and repeat.

Logged per iteration (CSV, and returned): sampled, newly valid, total valid, and the diversity of
all valid grasps (mean variance and mean range of the joints normalised by their limits: the
paper's figures, 3 -> 519 valid, variance 5.6e-3 -> 6.8e-3 -> 6.4e-3, range 0.12 -> 0.42).
Training continues from the previous iteration's weights (the set only grows). Two additions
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

import time
from pathlib import Path

import torch
from tensordict import TensorDict

from dextog_dist.config import Config
from dextog_dist.io import atomic_write_csv


def extend(data, pose, obj_index: int, texts: list[str], encoder) -> None:
    """Append metric poses (one object, one text each) to a TrainingSet in place."""
    from dextog_dist.pose import rot6d_to_matrix

    new_texts = [t for t in dict.fromkeys(texts) if t not in data.texts]
    if new_texts:
        data.text_emb = torch.cat((data.text_emb, encoder.encode(new_texts)))
        data.texts += new_texts
    index = {t: i for i, t in enumerate(data.texts)}
    n = pose.batch_size[0]
    rows = TensorDict({"trans": pose.trans.detach(), "rot": rot6d_to_matrix(pose.rot6d.detach()),
                       "qpos": pose.qpos.detach(), "obj": torch.full((n,), obj_index, dtype=torch.long),
                       "text": torch.tensor([index[t] for t in texts], dtype=torch.long)}, batch_size=[n])
    data.grasps = torch.cat((data.grasps, rows))
    data.tasks += [data.tasks[0]] * n


def amplify(rule_dataset: str | Path, task_id: str, out: str | Path, cfg: Config, iterations: int = 3,
            samples: int = 10240, epochs: int = 50, texts_per_object: int = 4, progress: bool = True,
            init: str | Path | None = None, objects: list[str] = (), min_steps: int = 0,
            min_q1: float = 0.0, overwrite: bool = False) -> list[dict]:
    """Run the bootstrapping loop; write ``out``/amplify_log.csv, the checkpoint in
    ``out``/checkpoint and the valid grasps found (source amplified) as ``out``/dataset.
    ``objects``: ids or folders of more seen objects of the task's family to sample on. An
    ``out`` holding an earlier run is refused unless ``overwrite`` (its checkpoint would be
    replaced by the first iteration's)."""
    from tqdm import tqdm

    from dextog_dist.dataset import read_dataset, write_dataset
    from dextog_dist.records import to_columns
    from dextog_dist.diffusion.data import add_object, load_training_set
    from dextog_dist.diffusion.train import build_model, epochs_for, init_model, train
    from dextog_dist.grasp.metrics import diversity
    from dextog_dist.hand.model import HandModel
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.language.templates import sample_descriptions
    from dextog_dist.objects.library import UNSEEN_SEEDS, resolve_object
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.records import GraspRecord, Provenance
    from dextog_dist.stages import generate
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
    out.mkdir(parents=True, exist_ok=True)
    d = cfg.diffusion
    hand = HandModel.from_config(cfg.hand)
    enc = TextEncoder.from_config(cfg.text)
    data = load_training_set([rule_dataset], hand, enc, d.object_points, d.object_clouds, tasks=[task_id])
    ds = read_dataset(rule_dataset)
    split = {o["id"]: o["split"] for o in ds.objects}
    objs = {oid: ObjectModel.load(ds.object_folder(oid)) for oid in data.object_ids}
    for o in extra:
        add_object(data, o)
        objs.setdefault(o.id, o)
        split.setdefault(o.id, "seen")
    if init is not None:
        model, d = init_model(init, hand, d, "dexdiffu", cfg.text.encoder, enc.dim)
    else:
        model = build_model("dexdiffu", hand, d, enc.dim)
    g = torch.Generator().manual_seed(cfg.seed)
    lo, hi = hand.joint_lower, hand.joint_upper
    log = [{"iteration": 0, "sampled": 0, "new_valid": len(data), "valid": len(data),
            **{k: v for k, v in diversity(data.grasps["qpos"], lo, hi).items() if k != "count"},
            "q1_new": float("nan"), "seconds": 0.0}]
    found: dict[str, list] = {oid: [] for oid in data.object_ids}
    t0 = time.perf_counter()
    per_object = max(1, samples // len(data.object_ids))
    done = 0  # epochs trained so far (train() counts epochs across resumes)
    for it in tqdm(range(1, iterations + 1), desc=f"amplify {task_id}", unit="iter", disable=not progress):
        done += epochs_for(len(data), d.batch, epochs, min_steps)
        train(model, data, d, out / "checkpoint", kind="dexdiffu", text_encoder=cfg.text.encoder, resume=it > 1,
              seed=cfg.seed + it, progress=False, epochs=done)
        sampled, new, q1_sum = 0, 0, 0.0
        for oi, oid in enumerate(data.object_ids):
            obj = objs[oid]
            texts = sample_descriptions(task_id, texts_per_object, seed=cfg.seed + 97 * it + oi)
            for k, text in enumerate(texts):
                n = per_object // len(texts) + (1 if k < per_object % len(texts) else 0)
                if n == 0:
                    continue
                gen = generate(model, hand, obj, cfg, n, text, enc, task=task_id, seed=cfg.seed + it, generator=g,
                               measure_q1="kept")
                pose, q1, pen = gen.pose, gen.q1, gen.pen_cm
                ok = gen.keep & (q1 >= min_q1) if min_q1 > 0 else gen.keep
                sampled += n
                if ok.any():
                    good = pose[ok]
                    extend(data, good, oi, [text] * good.batch_size[0], enc)
                    found[oid].append((good, text, q1[ok], pen[ok]))
                    new += good.batch_size[0]
                    q1_sum += float(q1[ok].sum())
        row = {"iteration": it, "sampled": sampled, "new_valid": new, "valid": len(data),
               **{k: v for k, v in diversity(data.grasps["qpos"], lo, hi).items() if k != "count"},
               "q1_new": q1_sum / new if new else float("nan"), "seconds": round(time.perf_counter() - t0, 2)}
        log.append(row)
        atomic_write_csv(out / "amplify_log.csv", log)
    grasps = {}
    for oid, parts in found.items():
        if not parts:
            continue
        pose = torch.cat([p for p, _, _, _ in parts])
        texts = [t for p, t, _, _ in parts for _ in range(p.batch_size[0])]
        rec = GraspRecord.create(pose, hand=hand.spec.name, object_id=oid, task=task_id, text=texts,
                                 source=Provenance.AMPLIFIED)
        # Q1 and penetration as measured when the grasps were kept
        rec = (rec.with_metric("pen_cm", torch.cat([e for _, _, _, e in parts]))
               .with_metric("q1", torch.cat([q for _, _, q, _ in parts])))
        grasps[oid] = to_columns(rec)
    write_dataset(out / "dataset", hand, [(objs[o], split[o]) for o in data.object_ids], grasps, [task_id],
                  overwrite=True)
    return log
