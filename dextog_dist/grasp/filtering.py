"""Applying a task's rule filter to a dataset's task-agnostic grasps (``dextog filter``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from dextog_dist.config import RuleConfig
from dextog_dist.dataset import DatasetError, read_dataset, records_to_arrays, write_dataset
from dextog_dist.grasp.rules import rule_pass
from dextog_dist.io import atomic_write_text
from dextog_dist.language.templates import sample_descriptions
from dextog_dist.records import Provenance
from dextog_dist.tasks import get_task


def filter_dataset(dataset: str | Path, task_id: str, out: str | Path, cfg: RuleConfig | None = None,
                   seed: int = 0, batch: int = 4096, overwrite: bool = False) -> dict:
    """Rule-filter the task-agnostic grasps of the task's objects; write the passing ones (source
    ``rule``, kind task-oriented, a sampled training description each) as a new dataset.

    Returns the report: candidates, passed and pass rate per object and in total.
    """
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.model import ObjectModel

    task = get_task(task_id)
    if not task.task_oriented:
        raise ValueError(f"task {task_id!r} is task-agnostic: there is no rule to filter with")
    ds = read_dataset(dataset)
    hand = HandModel.from_name(ds.hand["name"])
    if list(hand.joint_names) != ds.hand["joints"]:
        raise DatasetError(f"{dataset}: its hand joints differ from the shipped {hand.spec.name!r} hand's")
    rows, objects, kept = [], [], {}
    for entry in ds.objects:
        if entry["family"] != task.family:
            continue
        obj = ObjectModel.load(ds.object_folder(entry["id"]))
        objects.append((obj, entry["split"]))
        cols = ds.grasps(entry["id"])
        cand = np.flatnonzero(cols["kind"] == "task_agnostic") if cols else np.zeros(0, int)
        passed = np.zeros(len(cand), bool)
        if len(cand):
            rec = ds.records(entry["id"])[torch.as_tensor(cand)]
            for s in range(0, len(cand), batch):
                part = rec[s:s + batch]
                with torch.no_grad():
                    passed[s:s + batch] = rule_pass(task_id, hand, obj, part.pose, part.object_qpos[:, 0], cfg).numpy()
            good = rec[torch.as_tensor(np.flatnonzero(passed))]
            if good.batch_size[0]:
                n = good.batch_size[0]
                good.task_id = [task_id] * n
                good.source = [Provenance.RULE] * n
                good.text = sample_descriptions(task_id, n, seed=seed + len(rows))
                kept[entry["id"]] = records_to_arrays(good)
        rows.append({"object": entry["id"], "split": entry["split"], "candidates": int(len(cand)),
                     "passed": int(passed.sum()), "rate": float(passed.mean()) if len(cand) else float("nan")})
    if not objects:
        raise DatasetError(f"{dataset}: no {task.family} objects for task {task_id!r}")
    total_c = sum(r["candidates"] for r in rows)
    total_p = sum(r["passed"] for r in rows)
    report = {"task": task_id, "dataset": str(dataset), "objects": rows, "candidates": total_c, "passed": total_p,
              "rate": total_p / total_c if total_c else float("nan"), "thresholds": vars(cfg or RuleConfig())}
    out = write_dataset(out, hand, objects, kept, [task_id], overwrite=overwrite)
    atomic_write_text(Path(out) / "filter_report.json", json.dumps(report, indent=1) + "\n")
    return report
