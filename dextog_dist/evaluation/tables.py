"""``dextog eval RUN_DIR``: the paper's tables measured on a run's outputs.

Inputs: the run's dataset (``RUN_DIR/dataset``, format v1: analytic, rule and loop grasps of
the seen objects) and its DexDiffu checkpoint (``RUN_DIR/checkpoint``, the loop's learner).
The evaluation trains what the tables compare against on the same dataset with the same budget
(``eval.train_epochs``), into ``RUN_DIR/eval/models``: the baselines of ``eval.baselines``
(GraspTTA-TOG and UniDexGrasp-TOG with the text embedding, as the paper modifies them, and
GraspTTA-TOG's CVAE without its adaptation) and, for the Emb_H ablation, DexDiffu with and
without the hand encoder. Unseen objects are benchmark objects no training set holds.

Protocol (every cell carries its sample count; sampled cells are a mean over ``eval.seeds`` with
the standard deviation of the per-seed figures):
* Table I, task-agnostic: n grasps per object without text, refined (test-time collision
  handling, E_pen descent; applied to every baseline too, after its own adaptation);
  Q1 (``grasp.metrics`` protocol) and penetration (cm). Analytic row: the dataset's analytic
  grasps on seen objects, freshly synthesised ones (no lift filter) on unseen objects.
* Table II, task success: per task, n grasps per object of its family conditioned on a
  training phrasing, refined, the collision-free ones (penetration < 0.5 cm, as the paper
  filters) up to ``eval.verify_max`` verified in DexTOG-v1; the dataset row verifies the
  dataset's task-oriented grasps of that task.
* Table III, ablations: the twin DexDiffu models, raw samples (w. Emb_H) and refined (+ T):
  Q1, penetration, eta_f (share under 0.5 cm).
* Table IV, the loop's effect: success of grasps from each stage of the data engine for the
  task's family: raw analytic grasps, those passing the task's rule, the loop's task-oriented
  grasps. The verifier is a PPO policy trained on that data (``eval.ppo_frames`` > 0) or the
  scripted verifier.
* Diversity per bootstrapping round from ``loop_log.csv`` (and ``amplify_log.csv`` files).
* Language: rule pass and success of DexDiffu samples with training against held-out
  phrasings, and the analytic grasps' rule pass as the reference.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from dextog_dist.config import Config
from dextog_dist.errors import AssetError
from dextog_dist.io import read_csv
from dextog_dist.records import Columns as C

EVAL_FORMAT, EVAL_VERSION = "dextog-eval", 1


class EvalError(AssetError):
    """A run folder the benchmark cannot evaluate (no dataset, no checkpoint, no objects)."""


def cell(values, n: int | None = None) -> dict:
    """{mean, sd, n}: ``values`` are per-seed figures (sd over them) or one figure."""
    v = [float(x) for x in np.atleast_1d(values) if np.isfinite(x)]
    return {"mean": float(np.mean(v)) if v else float("nan"),
            "sd": float(np.std(v)) if len(v) > 1 else None, "n": int(n if n is not None else len(v))}


# ----------------------------------------------------------------------------------- inputs
def eval_objects(cfg: Config, ds) -> list[tuple[object, str]]:
    """Seen: the dataset's seen objects (``eval.seen_per_family`` per family); unseen: the first
    unseen benchmark objects of each family the run covers."""
    from dextog_dist.objects.library import UNSEEN_SEEDS, resolve_object

    E = cfg.eval
    out, per = [], {}
    for o in ds.objects:
        if o["split"] == "seen" and per.get(o["family"], 0) < E.seen_per_family:
            per[o["family"]] = per.get(o["family"], 0) + 1
            out.append((resolve_object(o["id"]), "seen"))
    for fam in sorted({o["family"] for o in ds.objects}):
        for s in UNSEEN_SEEDS[fam][: E.unseen_per_family]:
            obj = resolve_object(f"{fam}_{s:03d}")
            obj.sdf_grids()
            out.append((obj, "unseen"))
    if not out:
        raise EvalError(f"{ds.root}: no objects to evaluate")
    return out


def _dataset_cols(ds) -> dict[str, dict]:
    return {o["id"]: c for o in ds.objects if (c := ds.grasps(o["id"])) and len(c[C.TRANS])}


def _train_models(cfg: Config, ds_root: Path, out: Path, hand, encoder, progress: bool) -> dict:
    """The CVAE baseline and the Emb_H twins, trained once per run (re-used when present)."""
    import dataclasses

    from dextog_dist.diffusion.data import load_training_set
    from dextog_dist.diffusion.train import (
        build_model,
        epochs_for,
        load_checkpoint,
        read_meta,
        train,
    )

    models = {}
    d = cfg.diffusion
    data = load_training_set([ds_root], hand, encoder, d.object_points, d.object_clouds)
    epochs = epochs_for(len(data), d.batch, cfg.eval.train_epochs, cfg.eval.train_min_steps)
    for name, kind, hand_encoder in ([(b, b, True) for b in cfg.eval.baselines] +
                                     [("dexdiffu_hand", "dexdiffu", True), ("dexdiffu_nohand", "dexdiffu", False)]):
        folder = out / name
        if (folder / "meta.json").is_file() and int(read_meta(folder)["epoch"]) >= epochs:
            models[name] = load_checkpoint(folder, hand)[0]
            continue
        dcfg = dataclasses.replace(d, hand_encoder=hand_encoder)
        model = build_model(kind, hand, dcfg, encoder.dim)
        train(model, data, dcfg, folder, kind=kind, text_encoder=cfg.text.encoder, seed=cfg.seed, progress=progress,
              epochs=epochs)
        models[name] = load_checkpoint(folder, hand)[0]
    return models


# ---------------------------------------------------------------------------------- sampling
class _Draws:
    """Samples of one model for (object, text, seed), raw and refined, with their metrics;
    cached so that Tables I-III and the language rows share draws."""

    def __init__(self, hand, cfg: Config, encoder):
        self.hand, self.cfg, self.encoder = hand, cfg, encoder
        self._cache: dict = {}
        self.grasps = 0

    def __call__(self, model, name: str, obj, text: str | None, seed: int):
        """-> the stage's ``Generated`` (raw and refined poses, penetration and Q1 of both)."""
        key = (name, obj.id, text, seed)
        if key in self._cache:
            return self._cache[key]
        from dextog_dist.stages import generate

        # Tables I-III measure the generator and the collision refinement, not the task's soft
        # rule: no task is given to the refinement here.
        out = generate(model, self.hand, obj, self.cfg, self.cfg.eval.n, text, self.encoder, seed=seed,
                       measure_q1="all+raw")
        self._cache[key] = out
        self.grasps += self.cfg.eval.n
        return out


def _quality(hand, obj, pose) -> tuple[torch.Tensor, torch.Tensor]:
    from dextog_dist.grasp.metrics import grasp_q1, penetration_depth_cm

    with torch.no_grad():
        lp = hand.link_poses(pose)
        pen = penetration_depth_cm(hand, lp, obj, 0.0)
        return grasp_q1(hand, lp, obj, 0.0, penetration_cm=pen), pen


def _split_cells(per_seed: dict[int, list[torch.Tensor]], reduce) -> dict:
    vals = [reduce(torch.cat(v)) for v in per_seed.values() if v]
    n = sum(int(sum(len(x) for x in v)) for v in per_seed.values())
    return cell(vals, n)


# -------------------------------------------------------------------------------- verification
class _Verify:
    """Success of grasps (columns) of one task on one object on held-out starts
    (``verify.held_out_seeds``: seeds no label used), by the scripted controller and by a PPO
    policy: the one named, else the run's own policy of the task (``RUN_DIR/policies/<task>``,
    trained by the loop on the run's data). Counts episodes."""

    def __init__(self, cfg: Config, hand, out: Path, progress: bool, run_policies: Path | None = None):
        from dextog_dist.stages.verification import EnvCache

        self.cfg, self.hand, self.out, self.progress = cfg, hand, out, progress
        self.run_policies = run_policies
        self.seeds = cfg.verify.held_out_seeds()
        self.envs = EnvCache()
        self.episodes = 0

    def run_policy(self, task_id: str) -> str | None:
        folder = None if self.run_policies is None else self.run_policies / task_id
        return str(folder) if folder is not None and (folder / "policy.json").is_file() else None

    def __call__(self, obj, task_id: str, cols: dict, policy: str | None = None, ppo: bool = True,
                 scripted: bool = True) -> dict[str, np.ndarray]:
        """-> {"scripted": int8 verdicts, "ppo": int8 verdicts}; a column not asked for, or
        "ppo" without a policy, is empty."""
        from dextog_dist.records import take
        from dextog_dist.stages import verdicts, verify

        m = min(len(cols[C.TRANS]), self.cfg.eval.verify_max)
        empty = np.zeros(0, dtype=np.int8)
        if m == 0:
            return {"scripted": empty, "ppo": empty}
        cols, v = take(cols, slice(0, m)), self.cfg.verify
        kw = dict(seeds=self.seeds, jitter=v.jitter, envs=self.envs)
        out = {"scripted": empty, "ppo": empty}
        if scripted:
            out["scripted"] = verdicts(verify(task_id, obj, cols, self.hand.spec.name, self.cfg.ppo, **kw), v.threshold)
            self.episodes += m * len(self.seeds)
        policy = (policy or self.run_policy(task_id)) if ppo else None
        if policy is not None:
            out["ppo"] = verdicts(verify(task_id, obj, cols, self.hand.spec.name, self.cfg.ppo, policy=policy, **kw),
                                  v.threshold)
            self.episodes += m * len(self.seeds)
        return out

    def train_policy(self, obj, task_id: str, cols: dict, name: str) -> str | None:
        """A PPO policy trained from these grasps (Table IV), or None when eval.ppo_frames is 0."""
        if self.cfg.eval.ppo_frames <= 0 or not len(cols[C.TRANS]):
            return None
        import dataclasses

        from dextog_dist.rl.env import ppo_env
        from dextog_dist.rl.ppo import train_ppo

        pcfg = dataclasses.replace(self.cfg.ppo, total_frames=self.cfg.eval.ppo_frames,
                                   frames_per_batch=min(self.cfg.ppo.frames_per_batch, self.cfg.eval.ppo_frames),
                                   minibatch=min(self.cfg.ppo.minibatch, self.cfg.eval.ppo_frames))
        folder = self.out / "policies" / f"{name}_{task_id}_{obj.id}"
        train_ppo(lambda: ppo_env(task_id, obj.folder, cols, self.hand.spec.name, pcfg), pcfg, folder,
                  seed=self.cfg.seed, progress=False, task=task_id, hand=self.hand.spec.name, objects=[obj.id])
        return str(folder)


def _cells(parts: list[dict], key: str):
    ok = np.concatenate([p[key] for p in parts]) if parts else np.zeros(0)
    return cell(float(ok.mean()) if len(ok) else float("nan"), len(ok))


# ------------------------------------------------------------------------------------- tables
def _table_task_agnostic(cfg, hand, objects, ds_cols, models, draws, out_samples, progress) -> dict:
    from tqdm import tqdm

    from dextog_dist.records import from_columns
    from dextog_dist.stages import synthesize

    rows = {"analytic": {}, **{label: {} for label, _ in _generators(cfg)}}
    for split in ("seen", "unseen"):
        objs = [o for o, s in objects if s == split]
        if not objs:
            continue
        q_a, p_a = [], []
        for obj in tqdm(objs, desc=f"table I analytic {split}", disable=not progress, leave=False):
            cols = ds_cols.get(obj.id)
            if cols is not None and (m := (cols[C.SOURCE] == "analytic")).any():
                pose = from_columns({k: v[m] for k, v in cols.items()}, hand.spec.name, obj.id).pose
            else:
                rec = synthesize(hand, obj, cfg.eval.analytic_per_object, cfg, seed=cfg.eval.seeds[0], lift=False).record
                if rec is None:
                    continue
                pose = rec.pose
            q, p = _quality(hand, obj, pose)
            q_a.append(q), p_a.append(p)
        if q_a:
            q, p = torch.cat(q_a), torch.cat(p_a)
            rows["analytic"][split] = {"q1": cell(float(q.mean()), len(q)), "pen_cm": cell(float(p.mean()), len(p))}
            out_samples[f"pen_analytic_{split}"] = p.tolist()
        for label, name in _generators(cfg):
            qs, ps = {}, {}
            for seed in cfg.eval.seeds:
                for obj in objs:
                    dr = draws(models[name], name, obj, None, seed)
                    qs.setdefault(seed, []).append(dr.q1), ps.setdefault(seed, []).append(dr.pen_cm)
            rows[label][split] = {"q1": _split_cells(qs, lambda x: float(x.mean())),
                                  "pen_cm": _split_cells(ps, lambda x: float(x.mean()))}
            out_samples[f"pen_{name}_{split}"] = torch.cat([torch.cat(v) for v in ps.values()]).tolist()
    e = cfg.eval
    return {"title": (f"Task-agnostic grasps: Q1 and penetration (cm); the baselines trained on the run's dataset "
                      f"for {e.train_epochs} epochs and at least {e.train_min_steps} steps, DexDiffu is the run's "
                      f"checkpoint ({cfg.loop.rounds} loop rounds of at least {cfg.loop.train_min_steps} steps)"),
            "rows": rows}


def _generators(cfg) -> list[tuple[str, str]]:
    """(row label, model name) of the baselines, then DexDiffu."""
    from dextog_dist.config import BASELINE_LABELS

    return [(BASELINE_LABELS[b], b) for b in cfg.eval.baselines] + [("DexDiffu", "dexdiffu")]


def _table_ablation(cfg, objects, models, draws) -> dict:
    rows = {"w. Emb_H": {}, "w.o. Emb_H + T": {}, "w. Emb_H + T": {}}
    for split in ("seen", "unseen"):
        objs = [o for o, s in objects if s == split]
        if not objs:
            continue
        for label, name, refined in (("w. Emb_H", "dexdiffu_hand", False), ("w.o. Emb_H + T", "dexdiffu_nohand", True),
                                     ("w. Emb_H + T", "dexdiffu_hand", True)):
            qs, ps = {}, {}
            for seed in cfg.eval.seeds:
                for obj in objs:
                    dr = draws(models[name], name, obj, None, seed)
                    qs.setdefault(seed, []).append(dr.q1 if refined else dr.q1_raw)
                    ps.setdefault(seed, []).append(dr.pen_cm if refined else dr.pen_raw_cm)
            rows[label][split] = {"q1": _split_cells(qs, lambda x: float(x.mean())),
                                  "pen_cm": _split_cells(ps, lambda x: float(x.mean())),
                                  "eta_f": _split_cells(ps, lambda x: float((x < 0.5).float().mean()))}
    return {"title": "Ablations (twin models, same data and budget): Q1, penetration (cm), eta_f", "rows": rows}


def _table_success(cfg, hand, objects, ds_cols, models, draws, verify, tasks, progress, sheet) -> tuple[dict, list]:
    from tqdm import tqdm

    from dextog_dist.grasp.rules import rule_pass
    from dextog_dist.language.templates import sample_descriptions
    from dextog_dist.records import take, to_columns
    from dextog_dist.stages import rule_filter
    from dextog_dist.tasks import TASKS

    rows: dict = {"dataset (seen)": {}, **{f"{label} ({split})": {} for split in ("seen", "unseen")
                                           for label, _ in _generators(cfg)}}
    language = []
    for task_id in tqdm(tasks, desc="table II tasks", disable=not progress, leave=False):
        fam = TASKS[task_id].family
        ok_ds = []
        for obj, split in objects:
            cols = ds_cols.get(obj.id)
            if split != "seen" or obj.family != fam or cols is None:
                continue
            m = (cols[C.TASK] == task_id) & (cols[C.KIND] == "task_oriented") & (cols[C.SUCCESS] != 0)
            if m.any():
                ok_ds.append(verify(obj, task_id, {k: v[m] for k, v in cols.items()}))
        rows["dataset (seen)"][task_id] = _cells(ok_ds, "ppo")
        rows.setdefault("dataset (seen), scripted", {})[task_id] = _cells(ok_ds, "scripted")
        for split in ("seen", "unseen"):
            objs = [o for o, s in objects if s == split and o.family == fam]
            lang = {"task": task_id, "split": split}
            for label, name in _generators(cfg):
                phrasings = ("train", "heldout") if name == "dexdiffu" else ("train",)
                for phr in phrasings:
                    rates, rates_s, rules, n_ver, n_ver_s, n_rule = [], [], [], 0, 0, 0
                    for seed in cfg.eval.seeds:
                        succ, passed = [], []
                        for obj in objs:
                            text = sample_descriptions(task_id, 1, seed=seed, split=phr)[0]
                            dr = draws(models[name], name, obj, text, seed)
                            if name == "dexdiffu" and phr == "train" and not any(
                                    e["task"] == task_id and e["split"] == split for e in sheet):
                                k = min(cfg.eval.sheet_grasps, cfg.eval.n)
                                p = dr.pose[:k]
                                sheet.append({"task": task_id, "split": split, "object": obj.id, "text": text,
                                              "trans": p.trans.tolist(), "rot6d": p.rot6d.tolist(),
                                              "qpos": p.qpos.tolist(), "q1": dr.q1[:k].tolist(),
                                              "pen_cm": dr.pen_cm[:k].tolist()})
                            with torch.no_grad():
                                passed.append(rule_pass(task_id, hand, obj, dr.pose, 0.0, cfg.rules))
                            free = dr.collision_free
                            if free.any():
                                rec = dr.records(hand, obj, "amplified", free, task=task_id)
                                succ.append(verify(obj, task_id, to_columns(rec)))
                        s = np.concatenate([x["ppo"] for x in succ]) if succ else np.zeros(0)
                        s_s = np.concatenate([x["scripted"] for x in succ]) if succ else np.zeros(0)
                        p = torch.cat(passed) if passed else torch.zeros(0)
                        if len(s):
                            rates.append(s.mean())
                        if len(s_s):
                            rates_s.append(s_s.mean())
                        if len(p):
                            rules.append(float(p.float().mean()))
                        n_ver, n_ver_s, n_rule = n_ver + len(s), n_ver_s + len(s_s), n_rule + len(p)
                    if phr == "train":
                        rows[f"{label} ({split})"][task_id] = cell(rates, n_ver)
                        rows.setdefault(f"{label} ({split}), scripted", {})[task_id] = cell(rates_s, n_ver_s)
                    if name == "dexdiffu":
                        lang[f"rule_pass_{phr}"], lang[f"success_{phr}"] = cell(rules, n_rule), cell(rates, n_ver)
            # The reference: analytic (task-agnostic) grasps of the family passing this task's rule.
            passes = []
            for obj in objs:
                cols = ds_cols.get(obj.id)
                if cols is not None and (m := cols[C.SOURCE] == "analytic").any():
                    passes.append(rule_filter(hand, obj, take(cols, m), task_id, cfg.rules)[0])
            if passes:
                p = np.concatenate(passes)
                lang["rule_pass_analytic"] = cell(float(p.mean()), len(p))
            if objs:
                language.append(lang)
    return {"title": "Task-oriented success (share of grasps)", "rows": rows}, language


def _table_loop_effect(cfg, hand, objects, ds_cols, verify, tasks, progress) -> dict:
    from tqdm import tqdm

    from dextog_dist.records import take
    from dextog_dist.stages import rule_filter
    from dextog_dist.tasks import TASKS

    rows: dict = {"raw": {}, "rule": {}, "loop": {}}
    for task_id in tqdm(tasks, desc="table IV tasks", disable=not progress, leave=False):
        fam = TASKS[task_id].family
        res = {"raw": [], "rule": [], "loop": []}
        for obj, split in objects:
            cols = ds_cols.get(obj.id)
            if split != "seen" or obj.family != fam or cols is None:
                continue
            ana = cols[C.SOURCE] == "analytic"
            stage = {"raw": ana}
            if ana.any():
                ok, _ = rule_filter(hand, obj, take(cols, ana), task_id, cfg.rules)
                stage["rule"] = np.zeros(len(ana), bool)
                stage["rule"][np.flatnonzero(ana)[ok]] = True
            loop = (cols[C.TASK] == task_id) & (cols[C.KIND] == "task_oriented") & (cols[C.SUCCESS] != 0)
            # One common held-out grasp set per object: every other loop grasp. The loop's policy
            # trains on the others; every data's policy is tested on this set, on held-out starts.
            idx = np.flatnonzero(loop)
            test = np.zeros(len(loop), bool)
            test[idx[1::2]] = True
            stage["loop"] = loop & ~test if len(idx) > 1 else loop
            test_cols = None
            if test.any():
                test_cols = {k: v[test] for k, v in cols.items()}
            for name, m in stage.items():
                if not m.any():
                    continue
                sel = {k: v[m] for k, v in cols.items()}
                sel[C.TASK] = np.array([task_id] * int(m.sum()))
                # The data's own grasps under the scripted controller (their quality as data) ...
                res[name].append(verify(obj, task_id, sel, ppo=False))
                # ... and the policy trained on them, on the common held-out set.
                policy = verify.train_policy(obj, task_id, sel, name)
                if policy is not None and test_cols is not None:
                    res[name].append(verify(obj, task_id, test_cols, policy, scripted=False))
        for name, parts in res.items():
            rows[name][task_id] = _cells(parts, "ppo")
            rows.setdefault(f"{name}, scripted on its own grasps", {})[task_id] = _cells(parts, "scripted")
    how = (f"PPO trained on each data for {cfg.eval.ppo_frames} frames, tested on held-out loop grasps"
           if cfg.eval.ppo_frames else "no PPO (eval.ppo_frames = 0)")
    return {"title": f"Success by the data the verifier learns from ({how}; held-out starts)", "rows": rows}


def _diversity(run_dir: Path) -> dict:
    out = {}
    if (run_dir / "loop_log.csv").is_file():
        out["loop"] = [{k: r.get(k) for k in ("round", "valid", "mean_variance", "mean_range") if k in r}
                       for r in read_csv(run_dir / "loop_log.csv")]
    for path in sorted(run_dir.glob("**/amplify_log.csv")):
        out[str(path.parent.relative_to(run_dir))] = read_csv(path)
    return out


# ------------------------------------------------------------------------------------- driver
def evaluate_run(run_dir: str | Path, cfg: Config, progress: bool = True) -> dict:
    """Measure every table on a run folder; writes ``RUN_DIR/eval/tables.json`` and returns it."""
    from dextog_dist.dataset import read_dataset
    from dextog_dist.diffusion.train import load_checkpoint
    from dextog_dist.hand.model import HandModel
    from dextog_dist.io import atomic_write_text
    from dextog_dist.language.encoder import TextEncoder

    run_dir = Path(run_dir)
    if not (run_dir / "dataset" / "manifest.json").is_file():
        raise EvalError(f"{run_dir}: no dataset (run the loop first: python -m dextog_dist.loop)")
    if not (run_dir / "checkpoint" / "meta.json").is_file():
        raise EvalError(f"{run_dir}: no DexDiffu checkpoint in {run_dir / 'checkpoint'}")
    t0 = time.perf_counter()
    ds = read_dataset(run_dir / "dataset")
    hand = HandModel.from_config(cfg.hand)
    if ds.hand["name"] != hand.spec.name:
        raise EvalError(f"{run_dir}: the dataset is for hand {ds.hand['name']!r}, the config names {hand.spec.name!r}")
    encoder = TextEncoder.from_config(cfg.text)
    out = run_dir / "eval"
    objects = eval_objects(cfg, ds)
    ds_cols = _dataset_cols(ds)
    models = {"dexdiffu": load_checkpoint(run_dir / "checkpoint", hand)[0],
              **_train_models(cfg, run_dir / "dataset", out / "models", hand, encoder, progress)}
    draws = _Draws(hand, cfg, encoder)
    verify = _Verify(cfg, hand, out, progress, run_policies=run_dir / "policies")
    tasks = _tasks_with_objects(cfg.loop.tasks, objects)
    samples: dict = {}
    tables = {"task_agnostic": _table_task_agnostic(cfg, hand, objects, ds_cols, models, draws, samples, progress),
              "ablation": _table_ablation(cfg, objects, models, draws)}
    sheet: list = []
    tables["task_success"], language = _table_success(cfg, hand, objects, ds_cols, models, draws, verify, tasks,
                                                      progress, sheet)
    tables["loop_effect"] = _table_loop_effect(cfg, hand, objects, ds_cols, verify, tasks, progress)
    rep = {"format": EVAL_FORMAT, "version": EVAL_VERSION, "run_dir": str(run_dir), "eval": asdict(cfg.eval),
           "objects": [{"id": o.id, "family": o.family, "split": s} for o, s in objects], "tasks": tasks,
           "tables": tables, "language": language, "diversity": _diversity(run_dir), "samples": samples, "sheet": sheet,
           "sampler": {"sampler": cfg.diffusion.sampler, "steps": cfg.diffusion.sample_steps,
                       "ddim_eta": cfg.diffusion.ddim_eta, "refine_steps": cfg.diffusion.refine_steps},
           "counts": {"sampled_grasps": draws.grasps, "verified_episodes": verify.episodes},
           "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                       "torch": torch.__version__, "threads": torch.get_num_threads()},
           "seconds": round(time.perf_counter() - t0, 1)}
    atomic_write_text(out / "tables.json", json.dumps(rep, indent=1) + "\n")
    return rep


def _tasks_with_objects(tasks: list[str], objects) -> list[str]:
    from dextog_dist.tasks import TASKS

    fams = {o.family for o, _ in objects}
    return [t for t in tasks if TASKS[t].family in fams]


def read_tables(run_dir: str | Path) -> dict:
    path = Path(run_dir) / "eval" / "tables.json"
    if not path.is_file():
        raise EvalError(f"{run_dir}: no eval/tables.json (run: dextog eval {run_dir})")
    rep = json.loads(path.read_text())
    if rep.get("format") != EVAL_FORMAT or rep.get("version") != EVAL_VERSION:
        raise EvalError(f"{path}: not a {EVAL_FORMAT} v{EVAL_VERSION} file")
    return rep
