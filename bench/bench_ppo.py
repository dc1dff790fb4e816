"""PPO against the scripted controller per task, on an unseen object and held-out starts, with
learning curves and training speed.

    python bench/bench_ppo.py [--tasks ...] [--n 48] [--frames 6000] [--points 2] [--test-max 16]
                              [--workers 1] [--out runs/bench_ppo] [--ship DIR] [--set ppo.KEY=VALUE ...]
                              [--reuse-candidates] [--no-save]
    python bench/bench_ppo.py --speed [--tasks stapler_click] [--frames 2000]

Per task: candidates are the final poses of task-guided synthesis (``n`` attempts) that pass
the task's rule and, except for cap twisting (a fixed bottle), the lift test, on the family's
first seen benchmark object (PPO trains on these) and on its first unseen one (the test set, at
most ``test-max``). PPO (``ppo`` config: a residual on the scripted base, a fresh policy) trains
``frames`` frames on the seen candidates; at 0 frames and after every ``frames / points`` frames
the deterministic policy is tested on the unseen candidates over ``verify.starts`` held-out starts
(``verify.held_out_seeds``: object placements and hand jitters no training episode used), and the
scripted controller once on the same starts. Success of a grasp = share >= ``verify.threshold``.
``--ship DIR`` saves each task's final policy to DIR/<task> (policy.json version 8).
``--speed``: training frames per second (collect + update) with 1 and 2 env processes.

Figures: bench/results/ppo.json (rows of tasks not run stay, with their date); the learning
curves: bench/results/curves/ppo.json. Paper (DexTOG-80K, RL success): stapler 85%, spray press
57%, trigger 70%, bottle 81%, pen 26%.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import time
from pathlib import Path

import torch
from _timing import Results

PAPER = {"stapler_click": 0.85, "spray_press": 0.57, "spray_trigger": 0.70, "cap_twist": 0.81, "pen_press": 0.26}
FAMILY = {"stapler_click": "stapler", "spray_press": "spray_press", "spray_trigger": "spray_trigger",
          "cap_twist": "bottle", "pen_press": "pen"}
RESULTS = Path(__file__).resolve().parent / "results"


def candidates(hand, obj, task: str, n: int, seed: int, cache: Path, reuse: bool):
    """Rule-passing (and, for a task that lifts, lift-tested) task-guided grasps of ``obj``."""
    from dextog_dist.config import SynthesisConfig
    from dextog_dist.grasp.rules import rule_pass
    from dextog_dist.grasp.synthesis import Synthesiser
    from dextog_dist.sim.lift import lift_test
    from dextog_dist.tasks import get_task

    if reuse and cache.is_file():
        return torch.load(cache, weights_only=False)
    res = Synthesiser(hand, obj, SynthesisConfig(), task=task).run(n, seed=seed, progress=True)
    with torch.no_grad():
        pose = res.pose[rule_pass(task, hand, obj, res.pose)]
    if pose.batch_size[0] and not get_task(task).fixed_base:
        pose = pose[lift_test(hand, obj.folder, pose, progress=True).success]
    cache.parent.mkdir(parents=True, exist_ok=True)
    torch.save(pose, cache)
    return pose


def success(share, threshold: float) -> float:
    return float((share >= threshold).mean()) if len(share) else float("nan")


def speed(args, cfg, hand) -> None:
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.rl.env import ppo_env
    from dextog_dist.rl.ppo import PPOTrainer

    res = Results("ppo")
    task = args.tasks[0]
    obj = ObjectModel.generated(FAMILY[task], 0)
    pose = candidates(hand, obj, task, args.n, 0, Path(args.out) / f"candidates_{task}_{obj.id}_{args.n}.pt", True)
    for workers in (1, 2):
        pcfg = dataclasses.replace(cfg, workers=workers)
        trainer = PPOTrainer(pcfg, seed=0)
        t0 = time.perf_counter()
        trainer.train(functools.partial(ppo_env, task, obj.folder, pose, hand.spec.name, pcfg), args.frames,
                      progress=True)
        fps = args.frames / (time.perf_counter() - t0)
        print(f"{task}: {fps:.0f} frames/s with {workers} env process(es) ({args.frames} frames, start-up included)")
        res.add(f"PPO training speed, {workers} env process(es) ({task})", fps, "frames/s", ">= 250")
    res.save(keep=lambda f: not f.startswith("PPO training speed,"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", nargs="+", default=list(FAMILY))
    ap.add_argument("--n", type=int, default=48)
    ap.add_argument("--frames", type=int, default=6000)
    ap.add_argument("--points", type=int, default=2, help="curve points after the start (every frames/points)")
    ap.add_argument("--test-max", type=int, default=16)
    ap.add_argument("--workers", type=int, default=1, help="ppo.workers: env processes (TorchRL ParallelEnv)")
    ap.add_argument("--out", default="runs/bench_ppo")
    ap.add_argument("--ship", type=Path, default=None, help="save each task's final policy to SHIP/<task>")
    ap.add_argument("--set", action="append", default=[], metavar="ppo.KEY=VALUE", help="config overrides")
    ap.add_argument("--no-save", action="store_true", help="study runs: leave bench/results alone")
    ap.add_argument("--reuse-candidates", action="store_true", help="read the candidates an earlier run saved")
    ap.add_argument("--speed", action="store_true", help="training frames/s with 1 and 2 env processes")
    args = ap.parse_args()
    from dextog_dist.config import load_config
    from dextog_dist.hand.model import HandModel
    from dextog_dist.io import atomic_write_text
    from dextog_dist.objects.library import UNSEEN_SEEDS
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.rl.env import ppo_env
    from dextog_dist.rl.ppo import PPOTrainer
    from dextog_dist.stages.verification import EnvCache, verify

    full = load_config(overrides=args.set)
    cfg = dataclasses.replace(full.ppo, workers=args.workers)
    hand = HandModel.from_name("shadow")
    if args.speed:
        return speed(args, cfg, hand)
    v = full.verify
    seeds = v.held_out_seeds()
    res = Results("ppo")
    mine = tuple(f"{t}:" for t in args.tasks)
    curves_path = RESULTS / "curves/ppo.json"
    curves = json.loads(curves_path.read_text()) if curves_path.is_file() else {}
    print(f"PPO: {args.frames} frames per task, lr {cfg.lr}, batch {cfg.frames_per_batch}, base {cfg.base} "
          f"(residual {cfg.residual} x{cfg.residual_scale}); tests on {v.starts} held-out starts (seeds {seeds})")
    table = []
    for task in args.tasks:
        fam = FAMILY[task]
        seen, unseen = ObjectModel.generated(fam, 0), ObjectModel.generated(fam, UNSEEN_SEEDS[fam][0])
        unseen.sdf_grids()
        out = Path(args.out)
        train = candidates(hand, seen, task, args.n, 0, out / f"candidates_{task}_{seen.id}_{args.n}.pt",
                           args.reuse_candidates)
        test = candidates(hand, unseen, task, args.n, 1, out / f"candidates_{task}_{unseen.id}_{args.n}.pt",
                          args.reuse_candidates)[: args.test_max]
        m_train, m_test = train.batch_size[0], test.batch_size[0]
        print(f"{task}: {m_train} training candidates on {seen.id}, {m_test} test candidates on {unseen.id}")
        if not m_train or not m_test:
            continue
        envs = EnvCache()
        kw = dict(seeds=seeds, jitter=v.jitter, envs=envs)
        t0 = time.perf_counter()
        scripted = success(verify(task, unseen, test, hand.spec.name, cfg, **kw), v.threshold)
        print(f"{task}: scripted {scripted:.3f} on the test set ({time.perf_counter() - t0:.0f} s)")
        trainer = PPOTrainer(cfg, seed=0)
        make = functools.partial(ppo_env, task, seen.folder, train, hand.spec.name, cfg)
        curve, train_s, log = [], 0.0, []
        for k in range(args.points + 1):
            if k:
                t0 = time.perf_counter()
                trainer.train(make, args.frames // args.points, out=out / task, log=log, progress=True)
                train_s += time.perf_counter() - t0
            else:
                trainer.build(make)  # the fresh policy, tested before any training
            ppo = success(verify(task, unseen, test, hand.spec.name, cfg, policy=(trainer.actor, cfg), **kw),
                          v.threshold)
            reward = log[-1]["mean_reward"] if log else float("nan")
            curve.append({"frames": trainer.frames, "ppo_success": ppo, "scripted_success": scripted,
                          "train_mean_reward": reward})
            print(f"{task}: PPO {ppo:.3f} after {trainer.frames} frames (scripted {scripted:.3f})")
        envs.close()
        fps = trainer.frames / train_s if train_s else float("nan")
        if args.ship is not None:
            trainer.save(args.ship / task, task, hand.spec.name, [seen.id])
        res.add(f"{task}: scripted success, unseen {unseen.id}, held-out starts ({m_test} grasps)", scripted, "share")
        res.add(f"{task}: PPO success, {trainer.frames} frames, unseen", curve[-1]["ppo_success"], "share",
                f">= scripted {scripted:.2f}")
        res.add(f"{task}: PPO training speed (collect + update)", fps, "frames/s")
        curves[task] = {"train_object": seen.id, "test_object": unseen.id, "train_grasps": m_train,
                        "test_grasps": m_test, "starts": v.starts, "seeds": seeds, "curve": curve,
                        "config": dataclasses.asdict(cfg)}
        table.append((task, m_train, m_test, scripted, curve[-1]["ppo_success"], trainer.frames, fps))
        if not args.no_save:  # after every task: a cut-off run keeps the tasks it finished
            res.save(keep=lambda f: not f.startswith(mine))
            atomic_write_text(curves_path, json.dumps(curves, indent=1) + "\n")
    print("\n| task | train grasps | test grasps | scripted | PPO | frames | frames/s | paper |\n|---|---|---|---|---|---|---|---|")
    for task, a, b, s, p, f, fps in table:
        print(f"| {task} | {a} | {b} | {s:.2f} | {p:.2f} | {f} | {fps:.0f} | {PAPER[task]:.2f} |")


if __name__ == "__main__":
    main()
