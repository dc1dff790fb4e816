"""Analytic synthesis throughput and quality per family (the issue's targets).

    python bench/bench_synthesis.py [--families ...] [--n 512] [--steps 1500] [--seed 0]
                                    [--workers 2] [--set FIELD=VALUE] [--lift-set FIELD=VALUE]

Prints, per family (object seed 0): grasps accepted by the energy thresholds and the share of
them that pass the lift test (SAPIEN CPU); the final grasps (accepted and lifted, what
``dextog synthesize`` keeps with the default ``synthesis.lift_filter``); their mean Q1, mean
penetration (cm) and eta_f. Targets (2 CPU cores): >= 1 accepted grasp per second averaged over
families; mean Q1 >= 0.10; mean penetration <= 0.2 cm; lift pass >= 70% (of the energy-accepted
grasps: the final ones lift by construction). The failed lifts are counted by mode
(``sim.lift.failure_modes``: loose, left on the table, slipped), beside the median horizontal
grip force of the lifting and of the failing grasps, in object weights. n grasps run as one
batch (``--n 512`` = the default ``synthesis.batch``).

Families run in ``--workers`` processes side by side, one torch thread each when there are as
many cores as workers (what ``dextog synthesize --set synthesis.workers=2`` does). Throughput:
"acc/s" is a family's accepted grasps per second of its own synthesis on its core, times the
workers (the machine's rate when every core runs such a job; measured with the other worker
busy beside it, except for a last odd job); "wall" lines divide the totals by the wall time of
the whole run. ``--workers 1`` runs everything in this process with all threads (as the figures
recorded before 2026-12-17 were measured).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import torch
import yaml
from _timing import Results

from dextog_dist.config import LiftConfig, SynthesisConfig


def _replace(cfg, items: list[str]):
    for item in items:
        key, _, value = item.partition("=")
        cfg = dataclasses.replace(cfg, **{key: type(getattr(cfg, key))(yaml.safe_load(value))})
    return cfg


def run_family(fam: str, n: int, cfg: SynthesisConfig, lift_cfg: LiftConfig, seed: int, threads: int) -> dict:
    """Synthesis, then the lift test, of object 0 of ``fam``: counts, seconds and the metrics."""
    from dextog_dist.config import load_config
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.sim.lift import FAILURE_MODES, failure_modes, lift_test
    from dextog_dist.stages import synthesize

    torch.set_num_threads(threads)
    hand = HandModel.from_name("shadow")
    obj = ObjectModel.generated(fam, 0)
    obj.sdf_grids()  # built (or read from the cache) outside the timing
    t = time.perf_counter()
    # The stage without its lift test: the lift test runs below, for its failure modes too.
    rec = synthesize(hand, obj, n, dataclasses.replace(load_config(None, []), synthesis=cfg), seed=seed, lift=False).record
    t_syn = time.perf_counter() - t
    m = 0 if rec is None else rec.batch_size[0]
    res = lift_test(hand, obj.folder, rec.pose, lift_cfg) if m else None
    lifted = res.success if m else torch.zeros(0, dtype=torch.bool)
    modes = failure_modes(res, lift_cfg) if m else []
    out = {"family": fam, "accepted": m, "t_syn": t_syn, "t_all": time.perf_counter() - t,
           "lifted": int(lifted.sum()), "lift_share": float(lifted.float().mean()) if m else float("nan"),
           **{k: modes.count(k) for k in FAILURE_MODES[1:]}}
    if m:  # what separates lifting from failing grasps (sim.lift's docstring)
        grip_w = res.grip_xy_n / res.weight_n
        out.update(grip_xy_lifted=float(grip_w[lifted].median()) if lifted.any() else float("nan"),
                   grip_xy_failed=float(grip_w[~lifted].median()) if (~lifted).any() else float("nan"))
    if out["lifted"]:
        from dextog_dist.grasp.metrics import collision_free_rate

        pen, q1 = rec.metrics["pen_cm"][lifted], rec.metrics["q1"][lifted]
        out.update(q1=float(q1.mean()), q1_pos=float((q1 > 0).float().mean()), pen=float(pen.mean()),
                   eta_f=collision_free_rate(pen))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--families", nargs="+", default=["stapler", "spray_press", "spray_trigger", "bottle", "pen"])
    ap.add_argument("--n", type=int, default=512)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a synthesis config field, e.g. annealing_period=11 (repeatable)")
    ap.add_argument("--lift-set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a lift config field, e.g. solver_position_iterations=50 (repeatable)")
    ap.add_argument("--no-save", action="store_true", help="study runs: leave bench/results alone")
    args = ap.parse_args()
    if args.workers < 1:
        ap.error("--workers must be at least 1")
    cfg = _replace(SynthesisConfig(batch=args.n, steps=args.steps), args.set)
    lift_cfg = _replace(LiftConfig(), args.lift_set)
    workers = min(args.workers, len(args.families))
    threads = torch.get_num_threads() if workers == 1 else max(1, (os.cpu_count() or 1) // workers)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, {workers} workers x "
          f"{threads} threads, batch {args.n}, steps {args.steps}, period {cfg.annealing_period}, lift "
          f"{lift_cfg.solver_position_iterations} iterations / {lift_cfg.contact_offset_m * 1e3:g} mm"
          + "".join(f", {x}" for x in args.set + args.lift_set))
    t0 = time.perf_counter()
    from tqdm import tqdm

    jobs = [(fam, args.n, cfg, lift_cfg, args.seed, threads) for fam in args.families]
    bar = tqdm(total=len(jobs), desc="families", unit="family")
    if workers == 1:
        rows = []
        for job in jobs:
            rows.append(run_family(*job))
            bar.update()
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(run_family, *job) for job in jobs]
            for fut in futures:  # the rows stay in the asked order
                fut.add_done_callback(lambda _: bar.update())
            rows = [fut.result() for fut in futures]
    bar.close()
    wall = time.perf_counter() - t0
    print(f"{'family':14s} {'accepted':>8s} {'acc/s':>6s} {'lift':>5s} {'final':>5s} {'seconds':>8s} {'final/s':>7s} "
          f"{'loose':>5s} {'left':>5s} {'slipped':>7s} {'grip W ok/fail':>14s} {'Q1':>7s} {'Q1>0':>5s} {'pen cm':>7s} {'eta_f':>6s}")
    acc_rates, rates = [], []
    for r in rows:
        acc_rates.append(workers * r["accepted"] / r["t_syn"])
        rates.append(workers * r["lifted"] / r["t_all"])
        line = (f"{r['family']:14s} {r['accepted']:8d} {acc_rates[-1]:6.3f} {r['lift_share']:5.2f} {r['lifted']:5d} "
                f"{r['t_all']:8.1f} {rates[-1]:7.3f} {r['loose']:5d} {r['left']:5d} {r['slipped']:7d} "
                f"{r.get('grip_xy_lifted', float('nan')):6.1f}/{r.get('grip_xy_failed', float('nan')):<7.1f}")
        if r["lifted"]:
            line += f" {r['q1']:7.4f} {r['q1_pos']:5.2f} {r['pen']:7.3f} {r['eta_f']:6.2f}"
        print(line)
    total_acc, total_final = sum(r["accepted"] for r in rows), sum(r["lifted"] for r in rows)
    print(f"mean accepted grasps per second over families ({workers} cores busy): {sum(acc_rates) / len(acc_rates):.3f}")
    print(f"mean final (accepted and lifted) grasps per second over families: {sum(rates) / len(rates):.3f}")
    print(f"wall: {total_acc} accepted, {total_final} final in {wall:.0f} s: {total_acc / wall:.3f} accepted/s, "
          f"{total_final / wall:.3f} final/s (synthesis and lift tests, including process start-up)")
    res = Results("synthesis")
    res.add(f"analytic synthesis, accepted, batch {args.n}, {args.steps} steps, {workers} workers (mean over families)",
            sum(acc_rates) / len(acc_rates), "grasps/s", ">= 1/s")
    res.add(f"analytic synthesis + lift test, batch {args.n}, {args.steps} steps, {workers} workers (mean over families)",
            sum(rates) / len(rates), "grasps/s", ">= 1/s")
    res.add(f"analytic synthesis + lift test, wall clock of {len(rows)} families, {workers} workers",
            total_final / wall, "grasps/s")
    if not args.no_save:
        res.save()


if __name__ == "__main__":
    main()
