"""Evaluation of a trained generator (DexDiffu or the CVAE) against the issue's targets.

* Task-agnostic quality, per object and per split: n samples without text, refined (E_pen),
  then mean Q1, mean penetration (cm) and eta_f, before and after refinement (and the hand's
  mean depth under the table with ``diffusion.refine_table``).
* Language: for each task-oriented task with objects in the set, n samples per object
  conditioned on training phrasings and n on held-out phrasings, refined; the share passing the
  task's rule. Given analytic datasets, their task-agnostic grasps' rule pass rate on the same
  object is the reference (the issue's "20 times as often"); for an object without analytic
  grasps (an unseen one) the reference is the pooled rate over the datasets' objects of its
  family (``analytic_ref`` says which). ``rule_cf_pass_*``: the share that passes the rule and
  ends collision-free as well (penetration < 0.5 cm). With ``task_refine`` the text-conditioned
  samples are refined with their task's soft rule too (``diffusion.refine_task_weight``), as
  amplification and the loop's sampler do; off by default, because then the figure measures the
  refinement more than the model (on 2026-12-20 a model without task data, whose text has no
  effect, passed the spray-press rule 0.92-0.98 of the time with it).
Every figure carries its sample count; seeds are fixed by ``seed``.
"""

from __future__ import annotations

import torch

from dextog_dist.config import Config


def _mean(xs: list[float]) -> float:
    return float(sum(xs) / len(xs)) if xs else float("nan")


def evaluate_model(model, objects: list[tuple[object, str]], cfg: Config, n: int = 64, seed: int = 0,
                   analytic=None, progress: bool = True, task_refine: bool = False, partial=None) -> dict:
    """``objects``: (ObjectModel, split) pairs; ``analytic``: a Dataset, a list of them, or None.
    ``task_refine``: refine the text-conditioned samples with their task's soft rule as well.
    ``partial``: a JSON path rewritten (atomically) after every object with the rows so far
    (``"partial": true``), so a run that dies after an hour keeps what it measured."""
    import json

    from dextog_dist.io import atomic_write_text
    from tqdm import tqdm

    from dextog_dist.grasp.metrics import collision_free_rate
    from dextog_dist.grasp.rules import rule_pass
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.language.templates import sample_descriptions
    from dextog_dist.objects.library import resolve_object
    from dextog_dist.stages import generate
    from dextog_dist.tasks import TASKS

    hand, d = model.hand, cfg.diffusion
    enc = TextEncoder(cfg.text.encoder, use_cache=cfg.text.cache)
    g = torch.Generator().manual_seed(seed)
    rows, lang = [], []
    datasets = [] if analytic is None else (analytic if isinstance(analytic, (list, tuple)) else [analytic])
    family_pool: dict[tuple[str, str], tuple[float, int, str] | None] = {}  # (task, family) -> rate

    def analytic_rate(task_id: str, obj) -> tuple[float, int, str] | None:
        """(rule pass rate, grasps, "object" | "family") of the analytic grasps for a task."""
        for ds in datasets:
            if obj.id in {o["id"] for o in ds.objects} and (rec := ds.records(obj.id)) is not None:
                with torch.no_grad():
                    ok = rule_pass(task_id, hand, obj, rec.pose, rec.object_qpos[:, 0], cfg.rules)
                return float(ok.float().mean()), int(len(ok)), "object"
        key = (task_id, obj.family)
        if key not in family_pool:  # every unseen object of a family shares it: loaded and ruled once
            passed = total = 0
            for ds in datasets:
                for o in ds.objects:
                    if o["family"] != obj.family or (rec := ds.records(o["id"])) is None:
                        continue
                    other = resolve_object(str(ds.object_folder(o["id"])))
                    with torch.no_grad():
                        ok = rule_pass(task_id, hand, other, rec.pose, rec.object_qpos[:, 0], cfg.rules)
                    passed, total = passed + int(ok.sum()), total + int(len(ok))
            family_pool[key] = (passed / total, total, "family") if total else None
        return family_pool[key]

    def draw(obj, text, task_id=None, q1="none"):
        return generate(model, hand, obj, cfg, n, text, enc, task=task_id, seed=seed, generator=g,
                        task_refine=task_refine, measure_q1=q1)

    for obj, split in tqdm(objects, desc="evaluate", unit="object", disable=not progress):
        out = draw(obj, None, q1="all")
        rows.append({"object": obj.id, "family": obj.family, "split": split, "n": n, "q1": float(out.q1.mean()),
                     "pen_cm_before": float(out.pen_raw_cm.mean()), "pen_cm": float(out.pen_cm.mean()),
                     "eta_f_before": collision_free_rate(out.pen_raw_cm), "eta_f": collision_free_rate(out.pen_cm)})
        if out.table_raw_cm is not None:  # diffusion.refine_table: the hand's depth under the table
            rows[-1].update(table_cm_before=float(out.table_raw_cm.mean()), table_cm=float(out.table_cm.mean()))
        for task in (t for t in TASKS.values() if t.task_oriented and t.family == obj.family):
            entry = {"object": obj.id, "split": split, "task": task.id, "n": n}
            for phr in ("train", "heldout"):
                text = sample_descriptions(task.id, 1, seed=seed + len(lang), split=phr)[0]
                r = draw(obj, text, task.id)
                entry[f"rule_pass_{phr}"] = float(r.rule_ok.float().mean())
                # A rule can ask for more than a collision-free hand gives (the cap twist, above
                # all with task_refine): the share that also ends collision-free.
                entry[f"rule_cf_pass_{phr}"] = float(r.keep.float().mean())
                entry[f"text_{phr}"] = text
            ref = analytic_rate(task.id, obj)
            if ref is not None:
                entry["rule_pass_analytic"], entry["n_analytic"], entry["analytic_ref"] = ref
            lang.append(entry)
        if partial is not None:
            atomic_write_text(partial, json.dumps({"partial": True, "n_per_object": n, "seed": seed, "objects": rows,
                                                   "language": lang}, indent=1) + "\n")
    summary = {}
    for split in ("seen", "unseen"):
        sel = [r for r in rows if r["split"] == split]
        if sel:
            keys = ("q1", "pen_cm_before", "pen_cm", "eta_f_before", "eta_f", "table_cm_before", "table_cm")
            # Over the objects that have the figure: a held object (a pen) has no table depth.
            summary[split] = {k: _mean([r[k] for r in sel if k in r]) for k in keys if any(k in r for r in sel)}
            summary[split]["objects"] = len(sel)
            summary[split]["grasps"] = n * len(sel)
    for entry in lang:
        a = entry.get("rule_pass_analytic")
        entry["ratio_train"] = entry["rule_pass_train"] / a if a else float("nan")
    for split in ("seen", "unseen"):
        sel = [e for e in lang if e["split"] == split]
        if sel and split in summary:
            for k in ("rule_pass_train", "rule_pass_heldout", "rule_cf_pass_train", "rule_cf_pass_heldout"):
                summary[split][k] = _mean([e[k] for e in sel])
            refs = [e for e in sel if "rule_pass_analytic" in e]
            if refs:  # pooled: passes over grasps, so each entry weighs by its sample count
                summary[split]["rule_pass_analytic"] = (sum(e["rule_pass_analytic"] * e["n_analytic"] for e in refs)
                                                        / sum(e["n_analytic"] for e in refs))
    return {"n_per_object": n, "seed": seed, "objects": rows, "language": lang, "summary": summary,
            "sampler": d.sampler, "sample_steps": d.sample_steps, "ddim_eta": d.ddim_eta, "refine_steps": d.refine_steps,
            "refine_contact_steps": d.refine_contact_steps, "task_refine": task_refine}
