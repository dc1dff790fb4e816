"""The synthesis stage: analytic task-agnostic grasps (or task-guided rule grasps) for one
object, kept only when the lift test holds them; and ``synthesize_dataset``, the resumable
multi-object run behind ``dextog synthesize``."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from dextog_dist.config import Config
from dextog_dist.records import TASK_AGNOSTIC, GraspRecord, Provenance, to_columns


@dataclass
class Synthesized:
    """One object's synthesis: the kept grasps (source analytic, or rule when task-guided; None
    when none was kept), the optimiser's per-step history and the counts
    {attempted, accepted, lifted} (lifted -1: no lift test)."""

    record: GraspRecord | None
    history: list[dict] = field(default_factory=list)
    counts: dict = field(default_factory=dict)


def synthesize(hand, obj, n: int, cfg: Config, seed: int = 0, task: str | None = None, lift: bool | None = None,
               progress: bool = False) -> Synthesized:
    """n attempts on ``obj`` under ``cfg.synthesis``; the accepted grasps go through the lift test
    (``cfg.lift``) when ``lift`` (default: ``cfg.synthesis.lift_filter``). ``task``: task-guided
    synthesis (hands start at the task's part, its soft rule in the energy; the grasps enter as
    rule records). Metrics q1 and pen_cm are measured on the kept grasps."""
    from dextog_dist.grasp.metrics import grasp_q1, penetration_depth_cm
    from dextog_dist.grasp.synthesis import optimise_grasps
    from dextog_dist.language.templates import sample_descriptions

    pose, history = optimise_grasps(hand, obj, n, cfg.synthesis, seed=seed, progress=progress, task=task)
    counts = {"attempted": n, "accepted": 0 if pose is None else pose.batch_size[0], "lifted": -1}
    if pose is not None and (cfg.synthesis.lift_filter if lift is None else lift):
        from dextog_dist.sim.lift import lift_test

        ok = lift_test(hand, obj.folder, pose, cfg.lift, progress=progress).success
        counts["lifted"] = int(ok.sum())
        pose = pose[ok] if ok.any() else None
    if pose is None:
        return Synthesized(None, history, counts)
    lp = hand.link_poses(pose)
    pen = penetration_depth_cm(hand, lp, obj, 0.0)
    q1 = grasp_q1(hand, lp, obj, 0.0, penetration_cm=pen)
    task_id = TASK_AGNOSTIC if task is None else task
    rec = GraspRecord.create(pose, hand=hand.spec.name, object_id=obj.id, task=task_id,
                             text=sample_descriptions(task_id, pose.batch_size[0], seed=seed),
                             source=Provenance.ANALYTIC if task is None else Provenance.RULE)
    return Synthesized(rec.with_metric("q1", q1).with_metric("pen_cm", pen), history, counts)


def _synthesize_columns(hand, obj, n: int, cfg: Config, task: str | None, progress: bool):
    """One object as ``synthesize_dataset`` needs it: (grasp columns or None, history, counts)."""
    out = synthesize(hand, obj, n, cfg, seed=cfg.seed, task=task, progress=progress)
    return None if out.record is None else to_columns(out.record), out.history, out.counts


def _synthesize_in_worker(hand_cfg, folder: Path, seed: int, n: int, cfg: Config, task: str | None):
    """``_synthesize_columns`` in a worker process, which loads the hand and the object itself."""
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.model import ObjectModel

    return _synthesize_columns(HandModel.from_config(hand_cfg), ObjectModel.load(folder, seed=seed), n, cfg, task,
                               progress=False)


def _set_threads(n: int) -> None:
    torch.set_num_threads(n)


def _object_results(hand, todo: list, n: int, cfg: Config, task: str | None, progress: bool):
    """Yield (object, grasp columns or None, history, counts) for the objects of ``todo`` as they
    finish: in this process, or in ``cfg.synthesis.workers`` spawned processes (objects in
    completion order then; each object's grasps depend only on it and the seed)."""
    workers = min(cfg.synthesis.workers, len(todo))
    if workers <= 1:
        for obj in todo:
            yield obj, *_synthesize_columns(hand, obj, n, cfg, task, progress)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    from dextog_dist.hand.spec import load_spec

    # The workers build the hand from the config: it must be the hand given here.
    if load_spec(cfg.hand.name).name != hand.spec.name:
        raise ValueError(f"synthesis.workers > 1 builds the hand from hand.name={cfg.hand.name!r}, "
                         f"which is not the hand given ({hand.spec.name!r})")
    threads = max(1, (os.cpu_count() or 1) // workers)
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_set_threads,
                             initargs=(threads,)) as pool:
        futures = {pool.submit(_synthesize_in_worker, cfg.hand, obj.folder, obj.seed, n, cfg, task): obj for obj in todo}
        try:
            for fut in tqdm(as_completed(futures), total=len(futures), desc=f"synthesis ({workers} workers)",
                            unit="object", disable=not progress):
                yield futures[fut], *fut.result()
        except BaseException:
            pool.shutdown(cancel_futures=True)
            raise


def synthesize_dataset(hand, targets: list, n: int, cfg: Config, out: str | Path, task: str | None = None,
                       resume: bool = False, overwrite: bool = False, progress: bool = True,
                       report=print) -> dict:
    """Synthesise ``n`` grasps per object of ``targets`` (ObjectModels) into the dataset ``out``.

    The dataset is rewritten (atomically) after every object, so a run cut off after k objects
    leaves a valid dataset of those k; ``resume`` continues such a run: objects already in
    ``out`` keep their grasps and logs and are not synthesised again. ``out`` existing without
    ``resume`` or ``overwrite`` fails before any work. ``cfg.synthesis.workers`` > 1 synthesises
    that many objects at a time in worker processes. Returns {"objects", "grasps", "seconds"
    (wall time of this run's synthesis), "resumed"}.
    """
    from dextog_dist.dataset import DatasetError, read_dataset, write_dataset
    from dextog_dist.grasp.synthesis import write_history
    from dextog_dist.io import atomic_write_bytes
    from dextog_dist.objects.library import UNSEEN_SEEDS

    out = Path(out)
    task_id = task or TASK_AGNOSTIC
    grasps: dict[str, dict[str, np.ndarray]] = {}
    histories: dict[str, list[dict]] = {}  # this run's objects
    old_logs: dict[str, bytes] = {}  # resumed objects: their history CSVs as written before
    done: set[str] = set()  # object ids whose grasps are final (resumed or synthesised now)
    if out.exists():
        if not resume and not overwrite:
            raise DatasetError(f"{out} exists; pass --overwrite to replace it or --resume to continue it")
        if resume:
            ds = read_dataset(out)
            if ds.hand["name"] != hand.spec.name or ds.manifest["tasks"] != [task_id]:
                raise DatasetError(f"{out}: written for hand {ds.hand['name']!r} and tasks {ds.manifest['tasks']}, "
                                   f"cannot resume it for hand {hand.spec.name!r} and task {task_id!r}")
            extra = sorted({o["id"] for o in ds.objects} - {o.id for o in targets})
            if extra:
                raise DatasetError(f"{out}: holds objects {extra} that are not among the objects asked for; "
                                   "resume with the same object list")
            by_id = {o.id: o for o in targets}
            for o in ds.objects:
                # Grasps live in their object's frame: an object that changed since (a new
                # generator version) would be written beside grasps made for the old one.
                if json.loads((ds.object_folder(o["id"]) / "parts.json").read_text()) != by_id[o["id"]].parts_doc:
                    raise DatasetError(f"{out}: object {o['id']} differs from the one its grasps were made for "
                                       "(regenerated since?); synthesise it again with --overwrite")
                done.add(o["id"])
                if cols := ds.grasps(o["id"]):
                    grasps[o["id"]] = cols
                if (log := out / "logs" / f"{o['id']}_synthesis.csv").is_file():
                    old_logs[o["id"]] = log.read_bytes()
    objects = [(obj, "unseen" if obj.seed_in(UNSEEN_SEEDS) else "seen") for obj in targets]
    resumed = len(done)
    for obj in targets:
        if obj.id in done:
            report(f"{obj.id}: already in {out} ({len(grasps.get(obj.id, {}).get('trans', ()))} grasps), skipped")
    t = time.perf_counter()
    todo = [obj for obj in targets if obj.id not in done]
    for obj, cols, history, counts in _object_results(hand, todo, n, cfg, task, progress):
        histories[obj.id] = history
        if cols is not None:
            grasps[obj.id] = cols
        done.add(obj.id)
        # The whole folder again, in the asked order: a crash from here on keeps this object.
        have = [(o, s) for o, s in objects if o.id in done]
        write_dataset(out, hand, have, {o.id: grasps[o.id] for o, _ in have if o.id in grasps}, [task_id],
                      overwrite=True)
        for oid, rows in histories.items():
            write_history(rows, out / "logs" / f"{oid}_synthesis.csv")
        for oid, data in old_logs.items():
            atomic_write_bytes(out / "logs" / f"{oid}_synthesis.csv", data)
        lifted = f", {counts['lifted']} of them lift the object" if counts["lifted"] >= 0 else ""
        report(f"{obj.id}: {counts['accepted']} of {n} accepted{lifted}; "
               f"{0 if cols is None else len(cols['trans'])} kept ({len(have)}/{len(targets)} objects in {out})")
    return {"objects": len(targets), "grasps": sum(len(g["trans"]) for g in grasps.values()),
            "seconds": time.perf_counter() - t if todo else 0.0, "resumed": resumed}
