"""DexDiffu speed on this machine: sampling (DDIM and 100-step DDPM), refinement, training.

    python bench/bench_diffusion.py [--batch 1024] [--ddim-steps 10] [--refine-steps 200]
        [--precision auto|fp32|bf16] [--refine-method polyak|adam] [--bf16] [--no-ddpm] [--no-save]

An untrained model of the default size has the same cost as a trained one, so this needs no
checkpoint. Prints grasps per second for each stage and for sample + refine together (the
issue's target: >= 200 refined grasps per second for a batch of 1024 on 2 CPU cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import torch
from _timing import Results

from dextog_dist.config import DiffusionConfig
from dextog_dist.diffusion.model import DexDiffu, sample_bf16
from dextog_dist.diffusion.refine import refine
from dextog_dist.hand.model import HandModel
from dextog_dist.objects.model import ObjectModel


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def _near_object_grasps(hand, n: int):
    from dextog_dist.grasp.examples import bottle_side_wrap

    pose = bottle_side_wrap(n, jitter_m=0.01, jitter_rad=0.15)
    pose.qpos = pose.qpos.clamp(hand.joint_lower, hand.joint_upper)
    return pose


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--ddim-steps", type=int, default=10)
    ap.add_argument("--refine-steps", type=int, default=200)
    ap.add_argument("--bf16", action="store_true", help="train with the network autocast to bfloat16")
    ap.add_argument("--precision", default="auto", help="diffusion.sample_precision: auto, fp32 or bf16")
    ap.add_argument("--contact-steps", type=int, default=None,
                    help="diffusion.refine_contact_steps (contact keeping before the E_pen descent); default: the config's")
    ap.add_argument("--refine-method", default="polyak", help="diffusion.refine_method: polyak or adam")
    ap.add_argument("--no-save", action="store_true", help="print only, keep bench/results/diffusion.json")
    ap.add_argument("--no-ddpm", action="store_true", help="skip the 100-step DDPM figure")
    args = ap.parse_args()
    hand = HandModel.from_name("shadow")
    obj = ObjectModel.generated("bottle", 0)
    obj.sdf_grids()
    cfg = DiffusionConfig(bf16=args.bf16, sample_precision=args.precision, refine_method=args.refine_method,
                          refine_steps=args.refine_steps)
    if args.contact_steps is not None:
        cfg = dataclasses.replace(cfg, refine_contact_steps=args.contact_steps)
    model = DexDiffu(hand, cfg, 384).eval()
    cloud = obj.surface_points(0.0, cfg.object_points, seed=0)[0][0]
    text = torch.nn.functional.normalize(torch.randn(384), dim=0)
    B = args.batch
    print(f"machine: {platform.machine()}, torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"batch {B}, sampling in bf16: {sample_bf16(cfg.sample_precision, torch.device('cpu'))}, "
          f"training bf16 {args.bf16}, refinement {cfg.refine_method}, "
          f"params {sum(p.numel() for p in model.parameters()) / 1e6:.2f} M")
    model.sample(cloud, 8, text, steps=2)  # warm-up
    pose, dt = timed(lambda: model.sample(cloud, B, text, sampler="ddim", steps=args.ddim_steps))
    print(f"DDIM {args.ddim_steps} steps: {dt:.2f} s, {B / dt:.0f} grasps/s")
    g = torch.Generator().manual_seed(0)
    _, dtg = timed(lambda: model.sample(cloud, B, text, sampler="ddim", steps=args.ddim_steps, guidance=2.0, generator=g))
    print(f"DDIM {args.ddim_steps} steps with guidance (2 passes): {dtg:.2f} s, {B / dtg:.0f} grasps/s")
    if not args.no_ddpm:
        _, dt2 = timed(lambda: model.sample(cloud, B, text, sampler="ddpm"))
        print(f"DDPM {cfg.steps} steps: {dt2:.2f} s, {B / dt2:.0f} grasps/s")
    # Refinement cost depends on how many grasps penetrate (collision-free ones are frozen), so
    # it is timed on grasps near the object rather than on an untrained model's samples: a
    # bottle side-wrap grasp jittered by 1 cm in translation and 0.15 rad in the joints.
    near = _near_object_grasps(hand, B)
    (_, rep), dtr = timed(lambda: refine(hand, obj, near, cfg))
    print(f"refinement ({cfg.refine_contact_steps} contact-keeping steps, then at most {args.refine_steps}, {rep.grasp_steps} grasp-steps, before/after measured): "
          f"{dtr:.2f} s, {B / dtr:.0f} grasps/s; penetrating at start "
          f"{1 - rep.eta_f_before:.0%} (> 0.5 cm), pen {float(rep.pen_before_cm.mean()):.2f} -> "
          f"{float(rep.pen_after_cm.mean()):.2f} cm, eta_f {rep.eta_f_before:.2f} -> {rep.eta_f_after:.2f}")
    print(f"sample (DDIM {args.ddim_steps}) + refine ({args.refine_steps}): {B / (dt + dtr):.0f} refined grasps/s")
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    x0, clouds = model.training_inputs(pose[: cfg.batch], cloud.expand(cfg.batch, -1, -1))
    texts = text.expand(cfg.batch, -1)

    def step():
        loss = model.loss(x0, clouds, texts)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()
    _, dts = timed(lambda: [step() for _ in range(5)])
    print(f"training step (batch {cfg.batch}): {dts / 5 * 1000:.0f} ms, {5 * cfg.batch / dts:.0f} grasps/s")
    if args.no_save:
        return
    res = Results("diffusion")
    prec = "bf16" if sample_bf16(cfg.sample_precision, torch.device("cpu")) else "fp32"
    res.add(f"DDIM {args.ddim_steps} steps ({prec}), batch {B}", B / dt, "grasps/s")
    if not args.no_ddpm:
        res.add(f"DDPM {cfg.steps} steps, batch {B}", B / dt2, "grasps/s")
    res.add(f"refinement ({cfg.refine_method}, {cfg.refine_contact_steps} contact + <= {args.refine_steps} steps), batch {B}", B / dtr, "grasps/s")
    res.add(f"DDIM {args.ddim_steps} + refinement {cfg.refine_contact_steps} + {args.refine_steps}", B / (dt + dtr), "refined grasps/s", ">= 200/s")
    res.add(f"training, batch {cfg.batch}", 5 * cfg.batch / dts, "grasps/s")
    res.save()


if __name__ == "__main__":
    main()
