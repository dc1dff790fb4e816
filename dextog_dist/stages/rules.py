"""The rule stage: a task's rule (``grasp.rules.rule_pass``) over task-agnostic grasps, whose
passing grasps become the task's rule records; ``filter_dataset`` applies it to a dataset
(``dextog filter``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from dextog_dist.config import RuleConfig
from dextog_dist.records import Columns, Provenance, from_columns, n_rows, relabel, take


def rule_filter(hand, obj, cols: dict, task: str, rules: RuleConfig | None = None, seed: int = 0,
                batch: int = 4096) -> tuple[np.ndarray, dict]:
    """Which task-agnostic rows of ``cols`` (one object's columns) pass ``task``'s rule, and those
    rows relabelled as the task's rule records: task and kind set, source rule, unverified, a
    sampled training description each ({} when none passes). Task-oriented rows never pass."""
    from dextog_dist.grasp.rules import rule_pass
    from dextog_dist.language.templates import sample_descriptions

    n = n_rows(cols)
    passed = np.zeros(n, bool)
    cand = np.flatnonzero(cols[Columns.KIND] == Columns.KINDS[0]) if n else np.zeros(0, int)
    if len(cand):
        rec = from_columns(take(cols, cand), hand.spec.name, obj.id)
        ok = np.zeros(len(cand), bool)
        for s in range(0, len(cand), batch):
            part = rec[s:s + batch]
            with torch.no_grad():
                ok[s:s + batch] = rule_pass(task, hand, obj, part.pose, part.object_qpos[:, 0], rules).numpy()
        passed[cand[ok]] = True
    if not passed.any():
        return passed, {}
    sel = take(cols, passed)
    return passed, relabel(sel, task=task, texts=sample_descriptions(task, int(passed.sum()), seed=seed),
                           source=Provenance.RULE, success=Columns.UNVERIFIED)


def filter_dataset(dataset: str | Path, task_id: str, out: str | Path, cfg: RuleConfig | None = None,
                   seed: int = 0, overwrite: bool = False) -> dict:
    """Rule-filter the task-agnostic grasps of the task's objects; write the passing ones (rule
    records) as a new dataset with ``filter_report.json``. Returns the report: candidates,
    passed and pass rate per object and in total."""
    from dextog_dist.dataset import DatasetError, read_dataset, write_dataset
    from dextog_dist.hand.model import HandModel
    from dextog_dist.io import atomic_write_text
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.tasks import get_task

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
        cand = int((cols[Columns.KIND] == Columns.KINDS[0]).sum()) if cols else 0
        passed, good = rule_filter(hand, obj, cols, task_id, cfg, seed=seed + len(rows))
        if good:
            kept[entry["id"]] = good
        rows.append({"object": entry["id"], "split": entry["split"], "candidates": cand,
                     "passed": int(passed.sum()), "rate": float(passed.sum() / cand) if cand else float("nan")})
    if not objects:
        raise DatasetError(f"{dataset}: no {task.family} objects for task {task_id!r}")
    total_c = sum(r["candidates"] for r in rows)
    total_p = sum(r["passed"] for r in rows)
    report = {"task": task_id, "dataset": str(dataset), "objects": rows, "candidates": total_c, "passed": total_p,
              "rate": total_p / total_c if total_c else float("nan"), "thresholds": vars(cfg or RuleConfig())}
    out = write_dataset(out, hand, objects, kept, [task_id], overwrite=overwrite)
    atomic_write_text(Path(out) / "filter_report.json", json.dumps(report, indent=1) + "\n")
    return report
