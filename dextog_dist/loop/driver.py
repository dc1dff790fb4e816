"""The driver of the closed loop: analytic synthesis -> rule filtering -> rounds of (learner fit,
sampler generation, verifier verification) -> the dataset export and a report.

Everything a round needs is in the store (``loop.store``), so ``--resume`` continues a run after
a crash: objects already synthesised are skipped, rule records are deduplicated by uid, pending
candidates are verified, and the learner continues from its checkpoint. Roles run as Ray actors
(``actors``); weights move from the learner to the samplers through the object store
(``ray.put`` once per version). Bad input (unknown task, family, object that fails validation,
an out-of-range config value) fails here before any actor starts.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from dextog_dist.config import Config
from dextog_dist.io import atomic_write_csv, atomic_write_text


class LoopError(ValueError):
    """The loop cannot start: a bad config, task or object, or a run folder in the way."""


def plan(cfg: Config) -> list[tuple[object, str]]:
    """Validate the run and build its objects (into the asset cache, so actors only read them)."""
    from dextog_dist.objects.library import benchmark_set, resolve_object
    from dextog_dist.tasks import get_task

    for t in cfg.loop.tasks:
        if not get_task(t).task_oriented:
            raise LoopError(f"loop.tasks: {t!r} is task-agnostic; its grasps come from synthesis")
    entries = benchmark_set(tuple(cfg.loop.families), cfg.loop.per_family)
    out = []
    for e in entries:
        obj = resolve_object(f"{e.family}_{e.seed:03d}")
        obj.sdf_grids()
        out.append((obj, e.split))
    return out


def _merge(parts: list[dict]) -> dict:
    parts = [p for p in parts if p and len(p["trans"])]
    if not parts:
        return {}
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _export(store_cols: dict, limit: int) -> dict:
    """Per object: up to ``limit`` task-oriented (verified first, then unverified rule and
    amplified, never failed ones) and up to ``limit`` task-agnostic grasps."""
    out = {}
    for oid, c in store_cols.items():
        to = np.flatnonzero((c["kind"] == "task_oriented") & (c["success"] != 0))
        to = to[np.argsort(-c["success"][to], kind="stable")][:limit]
        ta = np.flatnonzero(c["kind"] == "task_agnostic")[:limit]
        keep = np.concatenate([to, ta])
        if len(keep):
            out[oid] = {k: v[keep] for k, v in c.items() if k != "uid"}
    return out


def run(cfg: Config, resume: bool = False, progress: bool = True) -> dict:
    """Validate, start the roles as actors, run every stage, export; the actors are removed
    at the end (also on error), the store's segments stay for ``--resume``."""
    import ray

    from dextog_dist.hand.model import HandModel
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.loop.raylocal import local_ray

    L = cfg.loop
    run_dir = Path(cfg.run_dir)
    store_root = run_dir / "store"
    if not resume and any((store_root / "segments").glob("*.npz")):
        raise LoopError(f"{run_dir} already holds a run's store: pass --resume to continue it, or another run_dir")
    objects = plan(cfg)
    by_id = {o.id: (o, split) for o, split in objects}
    hand = HandModel.from_config(cfg.hand)
    text_dim = TextEncoder.from_config(cfg.text).dim
    t0 = time.perf_counter()
    log: list[dict] = []
    timing: dict[str, float] = {}
    ctx = local_ray(L.local_cpus) if L.ray_address == "local" else _join(L.ray_address)
    run_name = run_id(cfg)
    started: list = []
    with ctx:
        try:
            return _stages(cfg, resume, progress, objects, by_id, hand, text_dim, run_dir, store_root, run_name, started,
                           log, timing, t0)
        finally:
            for a in started:  # the run's actors go with it (a shared cluster outlives the run)
                ray.kill(a, no_restart=True)


def run_id(cfg: Config) -> str:
    """The actor-name prefix of a run: stable per run folder, so the fault tests can find them."""
    import hashlib

    return "dextog-" + hashlib.sha1(str(Path(cfg.run_dir).resolve()).encode()).hexdigest()[:8]


def _stages(cfg, resume, progress, objects, by_id, hand, text_dim, run_dir, store_root, run_name, started, log,
            timing, t0):
    import ray
    from tqdm import tqdm

    import actors
    from dextog_dist.dataset import arrays_to_records, write_dataset
    from dextog_dist.grasp.rules import rule_pass
    from dextog_dist.language.templates import sample_descriptions
    from dextog_dist.tasks import TASKS

    L = cfg.loop

    def timed(name, t):
        timing[name] = timing.get(name, 0.0) + time.perf_counter() - t

    store = actors.store_actor(cfg, store_root, run_name)
    started.append(store)
    # ---------------------------------------------------------------- 1. analytic synthesis
    t = time.perf_counter()
    done = set(ray.get(store.query.remote(source="analytic")))
    todo = [o.id for o, _ in objects if o.id not in done]
    # Synthesis runs before any sampler or verifier exists, so it gets both roles' slots.
    n_synth = min(len(todo), L.samplers.count + L.verifiers.count)
    synths = actors.synthesiser_actors(cfg, run_name, n_synth) if todo else []
    started.extend(synths)
    futures = {synths[i % len(synths)].synthesize.remote(oid, L.analytic_per_object, cfg.seed): oid
               for i, oid in enumerate(todo)}
    synth_counts = {}
    for _ in tqdm(range(len(futures)), desc="analytic synthesis", unit="object", disable=not progress):
        ready, _ = ray.wait(list(futures), num_returns=1)
        oid = futures.pop(ready[0])
        cols, counts = ray.get(ready[0])
        synth_counts[oid] = counts
        if cols:
            ray.get(store.add.remote(oid, cols))
    for a in synths:  # free their memory for the next roles
        ray.kill(a, no_restart=True)
    started[:] = [x for x in started if all(x is not y for y in synths)]
    timed("synthesis", t)
    # ---------------------------------------------------------------- 2. rule filtering
    t = time.perf_counter()
    analytic = ray.get(store.query.remote(source="analytic"))
    rule_counts = {}
    for task_id in L.tasks:
        task = TASKS[task_id]
        for oid, cols in analytic.items():
            obj = by_id[oid][0]
            if obj.family != task.family:
                continue
            rec = arrays_to_records({k: v for k, v in cols.items() if k != "uid"}, hand.spec.name, oid)
            ok = rule_pass(task_id, hand, obj, rec.pose, 0.0, cfg.rules).numpy()
            rule_counts[f"{oid}/{task_id}"] = [int(ok.sum()), int(len(ok))]
            if ok.any():
                sel = {k: v[ok].copy() for k, v in cols.items() if k != "uid"}
                n = int(ok.sum())
                sel.update(task=np.array([task_id] * n), kind=np.array(["task_oriented"] * n),
                           source=np.array(["rule"] * n), success=np.full(n, -1, dtype=np.int8),
                           text=np.array(sample_descriptions(task_id, n, seed=cfg.seed)))
                ray.get(store.add.remote(oid, sel))
    timed("rules", t)
    # ---------------------------------------------------------------- 3. rounds
    learner = actors.learner_actor(cfg, text_dim, run_dir / "checkpoint", run_name)
    samplers = actors.sampler_actors(cfg, text_dim, run_name)
    verifiers = actors.verifier_actors(cfg, run_name)
    started.extend([learner, *samplers, *verifiers])
    jobs = [(o.id, t_id) for o, _ in objects for t_id in L.tasks if TASKS[t_id].family == o.family]
    for r in tqdm(range(L.rounds), desc="rounds", unit="round", disable=not progress):
        row = {"round": r}
        t = time.perf_counter()
        train_cols = {oid: {k: v[c["success"] != 0] for k, v in c.items()}
                      for oid, c in ray.get(store.query.remote()).items()}
        train_cols = {oid: c for oid, c in train_cols.items() if len(c["trans"])}
        if train_cols:
            version, weights, stats = ray.get(learner.fit.remote(train_cols, L.train_epochs, cfg.seed + r))
            ref = ray.put(weights)
            ray.get([s.set_weights.remote(version, ref) for s in samplers])
            row.update(version=version, train_grasps=stats["grasps"], loss=stats.get("loss", float("nan")))
        timed("learner", t)
        t = time.perf_counter()
        sampled = kept = 0
        pending_futures = {}
        for i, (oid, task_id) in enumerate(jobs):
            while ray.get(store.pending.remote()) > L.max_pending:  # backpressure: let verifiers catch up
                time.sleep(0.5)
            pending_futures[samplers[i % len(samplers)].generate.remote(oid, task_id, L.samples_per_task,
                                                                        cfg.seed + 1000 * r + i)] = oid
        for f, oid in pending_futures.items():
            cols, st = ray.get(f)
            sampled, kept = sampled + st["sampled"], kept + st["kept"]
            if cols:
                ray.get(store.add.remote(oid, cols))
        row.update(sampled=sampled, rule_kept=kept)
        timed("samplers", t)
        t = time.perf_counter()
        todo = ray.get(store.query.remote(kind="task_oriented", status=-1))
        vjobs = []
        for oid, cols in todo.items():
            for task_id in np.unique(cols["task"]):
                sel = {k: v[cols["task"] == task_id] for k, v in cols.items()}
                v = verifiers[len(vjobs) % len(verifiers)]
                vjobs.append((v.verify.remote(oid, str(task_id), {k: x for k, x in sel.items() if k != "uid"}),
                              sel["uid"]))
        verified = succeeded = 0
        for f, uids in vjobs:
            ok = ray.get(f)
            ray.get(store.set_success.remote(uids, ok))
            verified, succeeded = verified + len(ok), succeeded + int(ok.sum())
        row.update(verified=verified, succeeded=succeeded, seconds=round(time.perf_counter() - t0, 1))
        timed("verifiers", t)
        log.append(row)
        atomic_write_csv(run_dir / "loop_log.csv", log)
    counts = ray.get(store.counts.remote())
    final = ray.get(store.query.remote())
    # -------------------------------------------------------------------- 4. export and report
    export = _export(final, L.export_per_object)
    tasks = sorted({str(t) for c in export.values() for t in c["task"]} | set(L.tasks))
    write_dataset(run_dir / "dataset", hand, [by_id[oid] for oid in by_id], export, tasks, overwrite=True)
    report = {"objects": list(by_id), "synthesis": synth_counts, "rules": rule_counts, "rounds": log,
              "store": counts, "seconds": round(time.perf_counter() - t0, 1),
              "role_seconds": {k: round(v, 1) for k, v in timing.items()}}
    atomic_write_text(run_dir / "report.json", json.dumps(report, indent=1) + "\n")
    atomic_write_text(run_dir / "report.md", _markdown(report))
    return report


def _join(address: str):
    from contextlib import contextmanager

    @contextmanager
    def ctx():
        import ray

        ray.init(address=address)
        try:
            yield ray
        finally:
            ray.shutdown()

    return ctx()


def _markdown(rep: dict) -> str:
    lines = ["# DexTOG loop report", "", f"{len(rep['objects'])} objects, {rep['seconds']} s in all.", "",
             "## Records by source and task", "", "| source | task | records |", "|---|---|---|"]
    for src, per in sorted(rep["store"]["by_source"].items()):
        for task, n in sorted(per.items()):
            lines.append(f"| {src} | {task} | {n} |")
    lines += ["", "## Verified successes per task", "", "| task | successes |", "|---|---|"]
    for task, n in sorted(rep["store"]["verified_success"].items()):
        lines.append(f"| {task} | {n} |")
    lines += ["", "## Rounds", "", "| round | train grasps | sampled | rule kept | verified | succeeded | s |",
              "|---|---|---|---|---|---|---|"]
    for r in rep["rounds"]:
        lines.append(f"| {r['round']} | {r.get('train_grasps', 0)} | {r['sampled']} | {r['rule_kept']} | "
                     f"{r['verified']} | {r['succeeded']} | {r['seconds']} |")
    lines += ["", "## Time per role (s)", ""] + [f"- {k}: {v}" for k, v in rep["role_seconds"].items()]
    return "\n".join(lines) + "\n"
