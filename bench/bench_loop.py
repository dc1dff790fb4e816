"""The closed loop's throughput and where its time goes (issue: the Ray loop's benchmark).

    python bench/bench_loop.py [--config configs/local.yaml] [--set A.B=V ...] [--run-dir DIR]

Runs ``python -m dextog_dist.loop`` in-process on its config (a fresh run folder, default
``runs/bench_loop``) and prints, from the run's report: verified grasps per hour and per core,
each role's start-up, work and busy share (work / (actors x wall time)), and Ray's overhead
(dispatch + return messaging and the weight puts, against the work). Figures go to
``bench/results/loop.json`` too.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from _timing import Results


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", type=Path, default=Path("configs/local.yaml"))
    ap.add_argument("--set", action="append", default=[], metavar="A.B=VALUE")
    ap.add_argument("--run-dir", type=Path, default=Path("runs/bench_loop"))
    args = ap.parse_args()
    from dextog_dist.config import load_config
    import actors
    from dextog_dist.loop.driver import run

    if args.run_dir.exists():
        shutil.rmtree(args.run_dir)
    cfg = load_config(args.config, [*args.set, f"run_dir={args.run_dir}"])
    rep = run(cfg, actors, progress=True)
    led = rep["ledger"]
    verified = sum(r["verified"] for r in rep["rounds"])
    print(f"\nloop: {rep['seconds']} s wall, {rep['cluster_cpus']:g} CPUs, {verified} grasps verified "
          f"({sum(r['succeeded'] for r in rep['rounds'])} succeeded), "
          f"{rep['verified_per_hour_per_core']} verified per hour per core")
    print(f"{'role':12s} {'actors':>6s} {'start s':>8s} {'calls':>6s} {'work s':>8s} {'busy':>6s} {'dispatch s':>10s} "
          f"{'return s':>9s}")
    for role, v in sorted(led["roles"].items()):
        print(f"{role:12s} {v['actors']:6d} {v.get('startup_s', 0.0):8.1f} {v['calls']:6d} {v['work_s']:8.1f} "
              f"{v['busy_share']:6.2f} {v['dispatch_s']:10.3f} {v['return_s']:9.3f}")
    print(f"Ray overhead: {led['messaging_s']:.3f} s messaging + {led['put_s']:.4f} s weight puts "
          f"({led['put_bytes'] / 1e6:.1f} MB) against {led['work_s']:.1f} s of work = {led['overhead_share']:.4f}")
    res = Results("loop")
    res.add(f"loop verified grasps per hour per core ({args.config.name})", rep["verified_per_hour_per_core"],
            "grasps/h/core")
    res.add("loop wall time", rep["seconds"], "s", "<= 900 s (local default)")
    res.add("Ray overhead / work", led["overhead_share"], "ratio")
    for role, v in sorted(led["roles"].items()):
        res.add(f"busy share: {role}", v["busy_share"], "share")
    res.save()


if __name__ == "__main__":
    main()
