"""Analytic synthesis throughput and quality per family (the issue's targets).

    python bench/bench_synthesis.py [--families ...] [--n 256] [--steps 1500] [--seed 0] [--set FIELD=VALUE]

Prints, per family (object seed 0): grasps accepted by the energy thresholds and the share of
them that pass the lift test (SAPIEN CPU); the final grasps (accepted and lifted, what
``dextog synthesize`` keeps with the default ``synthesis.lift_filter``) per second of synthesis
plus lift test; the accepted grasps per second of synthesis alone (the issue's literal figure);
their mean Q1, mean penetration (cm) and eta_f. Targets (2 CPU cores): >= 1 accepted grasp per
second averaged over families (reported both ways); mean Q1 >= 0.10; mean penetration <= 0.2
cm; lift pass >= 70% (of the energy-accepted grasps: the final ones lift by construction).
n grasps run as one batch (``--n 256`` = the default ``synthesis.batch``).
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import torch
import yaml
from _timing import Results

from dextog_dist.config import LiftConfig, SynthesisConfig
from dextog_dist.grasp.metrics import collision_free_rate
from dextog_dist.grasp.synthesis import synthesize_object
from dextog_dist.hand.model import HandModel
from dextog_dist.objects.model import ObjectModel
from dextog_dist.sim.lift import lift_test


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--families", nargs="+", default=["stapler", "spray_press", "spray_trigger", "bottle", "pen"])
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a synthesis config field, e.g. annealing_period=11 (repeatable)")
    ap.add_argument("--no-save", action="store_true", help="study runs: leave bench/results alone")
    args = ap.parse_args()
    hand = HandModel.from_name("shadow")
    cfg = SynthesisConfig(batch=args.n, steps=args.steps)
    for item in args.set:
        key, _, value = item.partition("=")
        cfg = dataclasses.replace(cfg, **{key: type(getattr(cfg, key))(yaml.safe_load(value))})
    print(f"machine: {platform.machine()}, torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"batch {args.n}, steps {args.steps}, period {cfg.annealing_period}" + "".join(f", {x}" for x in args.set))
    print(f"{'family':14s} {'accepted':>8s} {'acc/s':>6s} {'lift':>5s} {'final':>5s} {'seconds':>8s} {'final/s':>7s} "
          f"{'Q1':>7s} {'Q1>0':>5s} {'pen cm':>7s} {'eta_f':>6s}")
    rates, acc_rates = [], []
    for fam in args.families:
        obj = ObjectModel.generated(fam, 0)
        obj.sdf_grids()  # built (or read from the cache) outside the timing
        t = time.perf_counter()
        rec, _, _ = synthesize_object(hand, obj, args.n, cfg, seed=args.seed, progress=False)
        t_syn = time.perf_counter() - t
        m = 0 if rec is None else rec.batch_size[0]
        acc_rates.append(m / t_syn)
        lifted = lift_test(hand, obj.folder, rec.pose, LiftConfig()).success if m else torch.zeros(0, dtype=torch.bool)
        dt = time.perf_counter() - t
        k = int(lifted.sum())
        rates.append(k / dt)
        if k == 0:
            print(f"{fam:14s} {m:8d} {m / t_syn:6.3f} {'-':>5s} {0:5d} {dt:8.1f} {0.0:7.3f}")
            continue
        pen, q1 = rec.metrics["penetration_cm"][lifted], rec.metrics["q1"][lifted]
        print(f"{fam:14s} {m:8d} {m / t_syn:6.3f} {float(lifted.float().mean()):5.2f} {k:5d} {dt:8.1f} {k / dt:7.3f} "
              f"{float(q1.mean()):7.4f} {float((q1 > 0).float().mean()):5.2f} {float(pen.mean()):7.3f} "
              f"{collision_free_rate(pen):6.2f}")
    print(f"mean final (accepted and lifted) grasps per second over families: {sum(rates) / len(rates):.3f}")
    print(f"mean accepted grasps per second of synthesis over families: {sum(acc_rates) / len(acc_rates):.3f}")
    res = Results("synthesis")
    res.add(f"analytic synthesis, accepted, batch {args.n}, {args.steps} steps (mean over families)",
            sum(acc_rates) / len(acc_rates), "grasps/s", ">= 1/s")
    res.add(f"analytic synthesis + lift test, batch {args.n}, {args.steps} steps (mean over families)",
            sum(rates) / len(rates), "grasps/s", ">= 1/s")
    if not args.no_save:
        res.save()


if __name__ == "__main__":
    main()
