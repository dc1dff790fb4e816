"""PPO success per task against the paper's DexTOG-80K row (issue 7), with the budget used.

    python bench/bench_ppo.py [--tasks ...] [--n 64] [--frames 20000] [--seeds 1] [--workers 1] [--out DIR]
                              [--n-for TASK=N ...] [--no-lift] [--set ppo.KEY=VALUE ...]
                              [--reuse-candidates] [--verify-only]

Per task, on the benchmark object of its family (seed 0): candidates are the final poses of
task-guided synthesis (``n`` attempts, ``Synthesiser(task=T)``) that pass the task's rule (the
energy thresholds are not applied: on two cores they leave a handful per task) and, as the
paper's rule stage checks its grasps, the lift test (``sim.lift``; not for cap twisting, whose
bottle is fixed; ``--no-lift`` skips it: on spray_press_000 77% of the rule-passing final poses
drop the pump when lifted, so without it the figure mostly measures the grasps). Then
* how deep the candidates' hands reach under the table top (the deepest collision primitive,
  median over the candidates; the episode starts there and PhysX pushes the links out);
* the scripted verifier's success share over the candidates;
* PPO (TorchRL, ``ppo`` config defaults: a residual on the scripted base) trained ``frames``
  frames over all candidates (goal-conditioned: one policy per task), then the deterministic
  policy's success share over the same candidates (``seeds`` episodes each), as the closed
  loop's verifier uses it.
Paper (DexTOG-80K, RL success): stapler 85%, spray press 57%, trigger 70%, bottle 81%, pen 26%.
Lift-and-hold runs on analytic task-agnostic grasps of the bottle instead (no rule).
Logs, policies and the candidates (reused with ``--reuse-candidates``) go under ``--out`` (default runs/bench_ppo);
figures to bench/results/ppo.json, where the rows of the tasks not run stay as they were (with their date).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import time
from pathlib import Path

import torch
from _timing import Results

PAPER = {"stapler_click": 0.85, "spray_press": 0.57, "spray_trigger": 0.70, "cap_twist": 0.81, "pen_press": 0.26}
FAMILY = {"stapler_click": "stapler", "spray_press": "spray_press", "spray_trigger": "spray_trigger",
          "cap_twist": "bottle", "pen_press": "pen", "lift_and_hold": "bottle"}


def candidates(hand, obj, task: str, n: int, seed: int):
    from dextog_dist.config import SynthesisConfig
    from dextog_dist.grasp.rules import rule_pass
    from dextog_dist.grasp.synthesis import Synthesiser

    if task == "lift_and_hold":
        synth = Synthesiser(hand, obj, SynthesisConfig())
        res = synth.run(n, seed=seed, progress=True)
        return res.pose[res.accepted]
    res = Synthesiser(hand, obj, SynthesisConfig(), task=task).run(n, seed=seed, progress=True)
    with torch.no_grad():
        ok = rule_pass(task, hand, obj, res.pose)
    return res.pose[ok]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", nargs="+", default=list(FAMILY))
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--n-for", nargs="*", default=[], metavar="TASK=N", help="synthesis attempts for one task")
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--out", default="runs/bench_ppo")
    ap.add_argument("--workers", type=int, default=1, help="ppo.workers: env processes (TorchRL ParallelEnv)")
    ap.add_argument("--no-lift", action="store_true", help="keep candidates that fail the lift test")
    ap.add_argument("--set", action="append", default=[], metavar="ppo.KEY=VALUE", help="PPO config overrides")
    ap.add_argument("--no-save", action="store_true", help="study runs: leave bench/results alone")
    ap.add_argument("--reuse-candidates", action="store_true",
                    help="read the candidates an earlier run saved under --out (same synthesis code only)")
    ap.add_argument("--verify-only", action="store_true",
                    help="verify the policies an earlier run saved under --out again, no training (after a "
                         "verifier change; implies --reuse-candidates; the saved training speeds stay)")
    args = ap.parse_args()
    args.reuse_candidates |= args.verify_only
    from dextog_dist.config import load_config
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.export import GENERATOR_VERSION
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.rl.env import ppo_env
    from dextog_dist.rl.ppo import load_policy, train_ppo, verify
    from dextog_dist.sim.lift import lift_test
    from dextog_dist.sim.scripted import scripted_verify
    from dextog_dist.tasks import get_task, hand_clears_table

    hand = HandModel.from_name("shadow")
    res = Results("ppo")
    # The saved rows of the tasks not run now stay (one task can be rerun alone; two runs of
    # different tasks can share the file). Rows of the tasks run now are replaced, older
    # figure names (a changed frame budget) included; so is the averaged speed figure that runs
    # before 2026-12-21 wrote.
    mine = tuple(f"{t}:" for t in args.tasks)

    def keep(figure: str) -> bool:
        if args.verify_only and figure.endswith("PPO training speed (collect + update)"):
            return True  # nothing was trained: the speed of the run that trained the policy stays
        return not figure.startswith(mine) and figure != "PPO training speed (collect + update)"

    cfg = dataclasses.replace(load_config(overrides=args.set).ppo, total_frames=args.frames, workers=args.workers)
    print(f"PPO: {args.frames} frames per task, lr {cfg.lr}, batch {cfg.frames_per_batch}, base {cfg.base} "
          f"(residual {cfg.residual} x{cfg.residual_scale}), physics {cfg.sim_freq} Hz, {cfg.workers} env process(es)")
    rows = []
    n_for = {k: int(v) for k, v in (item.split("=") for item in args.n_for)}
    for task in args.tasks:
        n = n_for.get(task, args.n)
        obj = ObjectModel.generated(FAMILY[task], 0)
        t0 = time.perf_counter()
        # --reuse-candidates reads the synthesis of an earlier run (keyed by the generator version:
        # objects change with it; NOT by the synthesis code, so reuse only on unchanged code).
        cache = Path(args.out) / f"candidates_{task}_{n}_gen{GENERATOR_VERSION}.pt"
        if args.reuse_candidates and cache.is_file():
            pose = torch.load(cache, weights_only=False)
        else:
            pose = candidates(hand, obj, task, n, seed=0)
            cache.parent.mkdir(parents=True, exist_ok=True)
            torch.save(pose, cache)
        n_rule = pose.batch_size[0]
        if not args.no_lift and n_rule and not get_task(task).fixed_base and task != "lift_and_hold":
            pose = pose[lift_test(hand, obj.folder, pose, progress=True).success]
            print(f"{task}: {n_rule} rule-passing candidates, {pose.batch_size[0]} pass the lift test")
        t_syn = time.perf_counter() - t0
        m = pose.batch_size[0]
        if m == 0:
            print(f"{task}: no candidates from {n} attempts")
            rows.append((task, 0, float("nan"), float("nan")))
            continue
        # How deep the recorded hands reach into the table (mm; the episode starts there and
        # PhysX pushes the links out at the first step): a grasp that needs it is not one a
        # real hand could take.
        # A held start's support (tasks.Task.support: the pen) does not touch the hand: no depth.
        sunk = (torch.relu(-hand.lowest_z(hand.link_poses(pose))).amax(-1) * 1e3
                if hand_clears_table(FAMILY[task]) else None)
        env = ppo_env(task, obj.folder, pose, hand.spec.name, dataclasses.replace(cfg, base="none"))
        t0 = time.perf_counter()
        scripted = float(scripted_verify(env.gym_env, seeds=args.seeds, progress=True, params=cfg.script)["success"].mean())
        t_scr = time.perf_counter() - t0
        env.close()
        folder = Path(args.out) / task
        if not args.verify_only:
            t0 = time.perf_counter()
            log = train_ppo(functools.partial(ppo_env, task, obj.folder, pose, hand.spec.name, cfg), cfg, folder, seed=0)
            t_ppo = time.perf_counter() - t0
        actor, _, pcfg = load_policy(folder)  # its own physics and base (verify-only: as it was trained)
        frames = pcfg.total_frames if args.verify_only else log[-1]["frames"]
        env = ppo_env(task, obj.folder, pose, hand.spec.name, pcfg)
        ppo = float(verify(actor, env, seeds=args.seeds)["success"].mean())
        env.close()
        trained = "verified again" if args.verify_only else f"{t_ppo:.0f} s, {frames / t_ppo:.0f} frames/s"
        if sunk is not None:
            print(f"{task}: the hand's deepest point under the table top: median {sunk.median():.1f} mm, "
                  f"max {sunk.max():.1f} mm, {int((sunk > 5).sum())} of {m} deeper than 5 mm")
        else:
            print(f"{task}: held start (the object's support does not touch the hand): no table depth")
        print(f"{task}: {m} candidates ({t_syn:.0f} s synthesis); scripted {scripted:.2f} ({t_scr:.0f} s); "
              f"PPO {ppo:.2f} after {frames} frames ({trained}); paper {PAPER.get(task, float('nan')):.2f}")
        rows.append((task, m, scripted, ppo))
        res.add(f"{task}: scripted success ({m} candidates)", scripted, "share")
        if sunk is not None:
            res.add(f"{task}: candidates' deepest hand point under the table (median)", float(sunk.median()), "mm")
        res.add(f"{task}: PPO success after {frames} frames", ppo, "share",
                f">= {PAPER[task]:.2f} (paper)" if task in PAPER else "")
        if not args.verify_only:
            res.add(f"{task}: PPO training speed (collect + update)", frames / t_ppo, "frames/s")
        if not args.no_save:  # after every task: a cut-off run keeps the tasks it finished
            res.save(keep=keep)
    print("\n| task | candidates | scripted | PPO | paper |\n|---|---|---|---|---|")
    for task, m, s, p in rows:
        print(f"| {task} | {m} | {s:.2f} | {p:.2f} | {PAPER.get(task, float('nan')):.2f} |")
    if not args.no_save:
        res.save(keep=keep)


if __name__ == "__main__":
    main()
