"""The device check for a session lent a GPU: one short script over the GPU paths.

    python bench/gpu_check.py [--device cuda] [--sim-backend physx_cuda] [--num-envs 512]
        [--batch 1024] [--synth-steps 1500] [--out DIR]

Sections, each timed on its own and each allowed to fail without stopping the others (the error
is recorded: a GPU session is short, and one broken path should not hide the rest):
* ``diffusion``: an untrained DexDiffu of the default size on ``--device``: DDIM 10 and DDPM 100
  sampling of ``--batch`` grasps, refinement of jittered bottle wraps, training steps at
  diffusion.batch and at 4x it (grasps/s each);
* ``synthesis``: the analytic synthesiser on ``--device`` for ``--batch`` grasps of bottle_000,
  ``--synth-steps`` steps: ms per step, accepted grasps and accepted grasps per second;
* ``sim``: DexTOG-v1 lift-and-hold on ``--sim-backend`` with ``--num-envs`` parallel envs under
  zero actions: control steps per second summed over envs, and the TorchRL wrapper's frames/s.
Writes gpu_check.json to ``--out`` (default: $OUT when set, else bench/results). The CPU smoke
test of the script itself: ``--device cpu --sim-backend physx_cpu --num-envs 1 --batch 16
--synth-steps 20``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import traceback
from pathlib import Path

import torch


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(fn, device):
    _sync(device)
    t = time.perf_counter()
    out = fn()
    _sync(device)
    return out, time.perf_counter() - t


def check_diffusion(args, device) -> dict:
    from dextog_dist.config import DiffusionConfig
    from dextog_dist.diffusion.model import DexDiffu
    from dextog_dist.diffusion.refine import refine
    from dextog_dist.grasp.examples import bottle_side_wrap
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.model import ObjectModel

    hand = HandModel.from_name("shadow", device=device)
    obj = ObjectModel.generated("bottle", 0, device=device)
    cfg = DiffusionConfig()
    model = DexDiffu(hand, cfg, 384).to(device).eval()
    cloud = obj.surface_points(0.0, cfg.object_points, seed=0)[0][0].to(device)
    text = torch.nn.functional.normalize(torch.randn(384, device=device), dim=0)
    B, out = args.batch, {}
    model.sample(cloud, 8, text, steps=2)  # warm-up (kernels, allocator)
    pose, dt = timed(lambda: model.sample(cloud, B, text, sampler="ddim", steps=10), device)
    out["ddim10_grasps_per_s"] = B / dt
    _, dt = timed(lambda: model.sample(cloud, B, text, sampler="ddpm"), device)
    out["ddpm100_grasps_per_s"] = B / dt
    near = bottle_side_wrap(B, jitter_m=0.01, jitter_rad=0.15).to(device)
    near.qpos = near.qpos.clamp(hand.joint_lower, hand.joint_upper)
    (_, rep), dt = timed(lambda: refine(hand, obj, near, cfg), device)
    out["refine_grasps_per_s"] = B / dt
    out["refine_eta_f_after"] = rep.eta_f_after
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    for bs in (cfg.batch, 4 * cfg.batch):
        p = pose[:bs].to(device) if bs <= B else pose.to(device)[torch.arange(bs, device=device) % B]
        x0, clouds = model.training_inputs(p, cloud.expand(bs, -1, -1))
        texts = text.expand(bs, -1)

        def step():
            loss = model.loss(x0, clouds, texts)["loss"]
            opt.zero_grad()
            loss.backward()
            opt.step()

        step()
        _, dt = timed(lambda: [step() for _ in range(5)], device)
        out[f"train_batch{bs}_grasps_per_s"] = 5 * bs / dt
    return out


def check_synthesis(args, device) -> dict:
    from dextog_dist.config import SynthesisConfig
    from dextog_dist.grasp.synthesis import Synthesiser
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.model import ObjectModel

    hand = HandModel.from_name("shadow", device=device)
    obj = ObjectModel.generated("bottle", 0, device=device)
    obj.sdf_grids()
    cfg = SynthesisConfig(batch=args.batch, steps=args.synth_steps)
    res, dt = timed(lambda: Synthesiser(hand, obj, cfg).run(args.batch, seed=0, progress=False), device)
    k = int(res.accepted.sum())
    return {"batch": args.batch, "steps": args.synth_steps, "seconds": dt, "ms_per_step": 1000 * dt / args.synth_steps,
            "accepted": k, "accepted_per_s": k / dt}


def check_sim(args, device) -> dict:
    from dextog_dist.grasp.examples import bottle_side_wrap
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.rl.env import RLTaskEnv
    from dextog_dist.sim.envs import make_env

    folder = ObjectModel.generated("bottle", 0).folder
    grasp = bottle_side_wrap()
    n, steps, out = args.num_envs, 200, {"backend": args.sim_backend, "num_envs": args.num_envs}
    env = make_env("lift_and_hold", folder, grasp, sim_backend=args.sim_backend, num_envs=n)
    env.reset(seed=0)
    a = torch.zeros(env.action_space.shape, device=device if args.sim_backend == "physx_cuda" else "cpu")
    t = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    dt = time.perf_counter() - t
    out["env_steps_per_s"] = n * steps / dt
    env.close()
    tenv = RLTaskEnv("lift_and_hold", folder, grasp, sim_backend=args.sim_backend, num_envs=n,
                     device=device if args.sim_backend == "physx_cuda" else "cpu")
    tenv.set_seed(0)
    t = time.perf_counter()
    tenv.rollout(100, break_when_any_done=False)
    out["torchrl_frames_per_s"] = n * 100 / (time.perf_counter() - t)
    tenv.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--sim-backend", default="physx_cuda")
    ap.add_argument("--num-envs", type=int, default=512)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--synth-steps", type=int, default=1500)
    ap.add_argument("--sections", nargs="+", default=["diffusion", "synthesis", "sim"])
    ap.add_argument("--out", default=os.environ.get("OUT") or str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    device = torch.device(args.device)
    report = {"machine": platform.machine(), "torch": torch.__version__, "device": str(device),
              "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None, "args": vars(args)}
    checks = {"diffusion": check_diffusion, "synthesis": check_synthesis, "sim": check_sim}
    for name in args.sections:
        t = time.perf_counter()
        try:
            report[name] = checks[name](args, device)
        except Exception as e:  # recorded, and the next section still runs
            report[name] = {"error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc(limit=6)}
        report[name]["wall_s"] = time.perf_counter() - t
        print(name, json.dumps(report[name], indent=1, default=str), flush=True)
    path = Path(args.out) / "gpu_check.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=1, default=str) + "\n")
    tmp.replace(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
