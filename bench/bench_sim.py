"""Physics throughput of the hand-object task (DexTOG-v1, CPU backend, one process).

    python bench/bench_sim.py [--steps 400] [--sim-freq 500]

Prints control steps per second of the ManiSkill env under zero actions (the hand holding the
bottle side-wrap grasp of the tests) and of the TorchRL wrapper, and the scripted verifier's
episodes per second. Target (issue 7): >= 1,000 control steps per second per CPU core.
"""

from __future__ import annotations

import argparse
import platform
import time

import torch
from _timing import Results


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--sim-freq", type=int, default=None, help="physics Hz (default: the env's)")
    args = ap.parse_args()
    from dextog_dist.grasp.examples import bottle_side_wrap
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.rl.env import RLTaskEnv
    from dextog_dist.sim.envs import SIM_FREQ, make_env
    from dextog_dist.sim.scripted import scripted_episode

    grasp = bottle_side_wrap()
    folder = ObjectModel.generated("bottle", 0).folder
    hz = args.sim_freq or SIM_FREQ
    print(f"machine: {platform.machine()}, torch threads {torch.get_num_threads()}, physics {hz} Hz, control 20 Hz")
    env = make_env("lift_and_hold", folder, grasp, sim_freq=hz)
    env.reset(seed=0)
    a = torch.zeros(env.action_space.shape)
    t = time.perf_counter()
    for k in range(args.steps):
        _, _, term, trunc, _ = env.step(a)
        if bool(term.any() or trunc.any()):
            env.reset()
    dt = time.perf_counter() - t
    print(f"ManiSkill env: {args.steps / dt:.0f} control steps/s ({args.steps * hz / 20 / dt:.0f} physics steps/s)")
    res = Results(f"sim_{hz}hz")
    res.add(f"ManiSkill control steps ({hz} Hz physics)", args.steps / dt, "steps/s", ">= 1000/s per core")
    t = time.perf_counter()
    n_ep = 5
    for s in range(n_ep):
        scripted_episode(env, 0, seed=s)
    eps = n_ep / (time.perf_counter() - t)
    print(f"scripted verifier: {eps:.2f} episodes/s (ends at success)")
    res.add("scripted verifier", eps, "episodes/s")
    env.close()
    tenv = RLTaskEnv("lift_and_hold", folder, grasp, sim_freq=hz)
    tenv.set_seed(0)
    t = time.perf_counter()
    tenv.rollout(args.steps, break_when_any_done=False)
    rate = args.steps / (time.perf_counter() - t)
    print(f"TorchRL wrapper rollout: {rate:.0f} control steps/s")
    res.add("TorchRL rollout (PPO frames, no learning)", rate, "frames/s")
    tenv.close()
    res.save()


if __name__ == "__main__":
    main()
