"""DexDiffu speed on this machine: sampling (DDIM and 100-step DDPM), refinement, training.

    python bench/bench_diffusion.py [--batch 1024] [--ddim-steps 10] [--refine-steps 200]
        [--precision auto|fp32|bf16] [--refine-method polyak|adam] [--bf16] [--no-ddpm] [--no-save]
        [--contact-steps N] [--checkpoint CKPT --object ID] [--repeat 3]

An untrained model of the default size has the same sampling cost as a trained one, so this
needs no checkpoint: the refinement is then timed on jittered bottle wraps. The refinement's
cost depends on how far the samples are from collision-free and touching, so with
``--checkpoint`` (and ``--object``, an unseen one for the issue's case) it samples that trained
model on the object (task-agnostic) and refines its own samples. Prints grasps per second for
each stage and for sample + refine together (the issue's target: >= 200 refined grasps per
second for a batch of 1024 on 2 CPU cores).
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


def timed(fn, repeat: int = 1):
    """fn's last output and the median of ``repeat`` wall times (this machine's timings vary by
    up to a third between runs minutes apart)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, sorted(times)[len(times) // 2]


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
    ap.add_argument("--repeat", type=int, default=3, help="DDIM sampling and refinement: median of this many runs")
    ap.add_argument("--no-save", action="store_true", help="print only, keep bench/results/diffusion.json")
    ap.add_argument("--no-ddpm", action="store_true", help="skip the 100-step DDPM figure")
    ap.add_argument("--checkpoint", help="time the refinement on this trained model's own samples")
    ap.add_argument("--object", default="bottle_008", help="the object its samples are drawn on (with --checkpoint)")
    args = ap.parse_args()
    hand = HandModel.from_name("shadow")
    over = dict(bf16=args.bf16, sample_precision=args.precision, refine_method=args.refine_method,
                refine_steps=args.refine_steps, sample_steps=args.ddim_steps)
    if args.contact_steps is not None:
        over["refine_contact_steps"] = args.contact_steps
    if args.checkpoint:
        from dextog_dist.diffusion.train import load_checkpoint
        from dextog_dist.objects.library import resolve_object

        model, _ = load_checkpoint(args.checkpoint, hand)
        model.eval()
        obj = resolve_object(args.object)
        # Sampling reads the model's cfg (its networks and pose space, with this run's sampling
        # settings); the refinement takes this run's config, as the commands do.
        model.cfg = dataclasses.replace(model.cfg, **over)
        cfg = DiffusionConfig(**over)
        text = None  # task-agnostic samples, as the quality target's
    else:
        obj = ObjectModel.generated("bottle", 0)
        cfg = DiffusionConfig(**over)
        model = DexDiffu(hand, cfg, 384).eval()
        text = torch.nn.functional.normalize(torch.randn(384), dim=0)
    obj.sdf_grids()
    cloud = obj.surface_points(0.0, cfg.object_points, seed=0)[0][0]
    B = args.batch
    print(f"model: {args.checkpoint or 'untrained'}, refinement on "
          f"{f'its samples on {obj.id}' if args.checkpoint else 'jittered bottle wraps'}")
    print(f"machine: {platform.machine()}, torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"batch {B}, sampling in bf16: {sample_bf16(cfg.sample_precision, torch.device('cpu'))}, "
          f"training bf16 {args.bf16}, refinement {cfg.refine_method}, "
          f"params {sum(p.numel() for p in model.parameters()) / 1e6:.2f} M")
    model.sample(cloud, 8, text, steps=2)  # warm-up
    g = torch.Generator()  # each repeat draws the same samples
    pose, dt = timed(lambda: model.sample(cloud, B, text, sampler="ddim", steps=args.ddim_steps, generator=g.manual_seed(0)),
                     args.repeat)
    print(f"DDIM {args.ddim_steps} steps: {dt:.2f} s, {B / dt:.0f} grasps/s")
    g = torch.Generator().manual_seed(0)
    if text is not None:
        _, dtg = timed(lambda: model.sample(cloud, B, text, sampler="ddim", steps=args.ddim_steps, guidance=2.0,
                                            generator=g))
        print(f"DDIM {args.ddim_steps} steps with guidance (2 passes): {dtg:.2f} s, {B / dtg:.0f} grasps/s")
    if not args.no_ddpm:
        _, dt2 = timed(lambda: model.sample(cloud, B, text, sampler="ddpm"))
        print(f"DDPM {cfg.steps} steps: {dt2:.2f} s, {B / dt2:.0f} grasps/s")
    # Refinement cost depends on how many grasps penetrate (collision-free ones are frozen), so
    # without a checkpoint it is timed on grasps near the object rather than on an untrained
    # model's samples: a bottle side-wrap grasp jittered by 1 cm and 0.15 rad in the joints.
    # Timed as the sampler actor and amplification run it (measure=False); a second, measured
    # run gives the penetration and eta_f before and after.
    near = pose if args.checkpoint else _near_object_grasps(hand, B)
    refine(hand, obj, near[:8], cfg, measure=False)  # warm-up (the object's cached surface samples)
    _, dtr = timed(lambda: refine(hand, obj, near, cfg, measure=False), args.repeat)
    (_, rep), dtm = timed(lambda: refine(hand, obj, near, cfg))
    print(f"refinement ({cfg.refine_contact_steps} contact-keeping steps, then at most {args.refine_steps}, "
          f"{rep.grasp_steps} grasp-steps): {dtr:.2f} s, {B / dtr:.0f} grasps/s ({dtm:.2f} s with the before/after "
          f"measurement); penetrating at start {1 - rep.eta_f_before:.0%} (> 0.5 cm), pen "
          f"{float(rep.pen_before_cm.mean()):.2f} -> {float(rep.pen_after_cm.mean()):.2f} cm, eta_f "
          f"{rep.eta_f_before:.2f} -> {rep.eta_f_after:.2f}")
    print(f"sample (DDIM {args.ddim_steps}) + refine ({cfg.refine_contact_steps} + {args.refine_steps}): "
          f"{B / (dt + dtr):.0f} refined grasps/s")
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    tb = min(cfg.batch, B)  # the training batch (the config's, or all samples when fewer)
    x0, clouds = model.training_inputs(pose[:tb], cloud.expand(tb, -1, -1))
    texts = (text if text is not None else torch.zeros(model.text_dim)).expand(tb, -1)

    def step():
        loss = model.loss(x0, clouds, texts)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()
    _, dts = timed(lambda: [step() for _ in range(5)])
    print(f"training step (batch {tb}): {dts / 5 * 1000:.0f} ms, {5 * tb / dts:.0f} grasps/s")
    if args.no_save:
        return
    res = Results("diffusion" if not args.checkpoint else "diffusion_checkpoint")
    prec = "bf16" if sample_bf16(cfg.sample_precision, torch.device("cpu")) else "fp32"
    res.add(f"DDIM {args.ddim_steps} steps ({prec}), batch {B}", B / dt, "grasps/s")
    if not args.no_ddpm:
        res.add(f"DDPM {cfg.steps} steps, batch {B}", B / dt2, "grasps/s")
    res.add(f"refinement ({cfg.refine_method}, {cfg.refine_contact_steps} contact + <= {args.refine_steps} steps), batch {B}", B / dtr, "grasps/s")
    res.add(f"DDIM {args.ddim_steps} + refinement {cfg.refine_contact_steps} + {args.refine_steps}", B / (dt + dtr), "refined grasps/s", ">= 200/s")
    res.add(f"training, batch {tb}", 5 * tb / dts, "grasps/s")
    res.save()


if __name__ == "__main__":
    main()
