"""Analytic synthesis throughput and quality per family (the issue's targets).

    python bench/bench_synthesis.py [--families ...] [--n 64] [--steps 1500] [--seed 0]

Prints, per family (object seed 0): accepted grasps, accepted per second on this machine
(optimisation only), mean Q1 and mean penetration (cm) of the accepted grasps, eta_f, and the
lift-test pass rate of the accepted grasps (SAPIEN CPU, its seconds apart). Targets (2 CPU
cores): >= 1 accepted grasp per second averaged over families; mean Q1 >= 0.10; mean
penetration <= 0.2 cm; lift pass >= 70%.
"""

from __future__ import annotations

import argparse
import platform
import time

import torch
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
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    hand = HandModel.from_name("shadow")
    cfg = SynthesisConfig(batch=args.n, steps=args.steps)
    print(f"machine: {platform.machine()}, torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"batch {args.n}, steps {args.steps}")
    print(f"{'family':14s} {'accepted':>9s} {'seconds':>8s} {'per s':>7s} {'Q1':>7s} {'Q1>0':>5s} {'pen cm':>7s} "
          f"{'eta_f':>6s} {'lift':>5s} {'lift s':>6s}")
    rates = []
    for fam in args.families:
        obj = ObjectModel.generated(fam, 0)
        obj.sdf_grids()  # built (or read from the cache) outside the timing
        t = time.perf_counter()
        rec, _, _ = synthesize_object(hand, obj, args.n, cfg, seed=args.seed, progress=False)
        dt = time.perf_counter() - t
        m = 0 if rec is None else rec.batch_size[0]
        rates.append(m / dt)
        if rec is None:
            print(f"{fam:14s} {0:9d} {dt:8.1f} {0.0:7.3f} {'-':>7s} {'-':>7s} {'-':>6s}")
            continue
        pen = rec.metrics["penetration_cm"]
        t = time.perf_counter()
        lifted = lift_test(hand, obj.folder, rec.pose, LiftConfig()).success
        lift_dt = time.perf_counter() - t
        q1 = rec.metrics["q1"]
        print(f"{fam:14s} {m:9d} {dt:8.1f} {m / dt:7.3f} {float(q1.mean()):7.4f} {float((q1 > 0).float().mean()):5.2f} "
              f"{float(pen.mean()):7.3f} {collision_free_rate(pen):6.2f} {float(lifted.float().mean()):5.2f} {lift_dt:6.1f}")
    print(f"mean accepted per second over families: {sum(rates) / len(rates):.3f}")
    res = Results("synthesis")
    res.add(f"analytic synthesis, batch {args.n}, {args.steps} steps (mean over families)", sum(rates) / len(rates),
            "accepted/s", ">= 1/s")
    res.save()


if __name__ == "__main__":
    main()
