"""Refinement settings compared on the same samples: Q1, contacts, penetration, cost.

    python bench/study_refine.py --checkpoint DIR --objects spray_press_006 bottle_008 [-n 64]
        --variant base: --variant c200:refine_contact_steps=200 [--variant NAME:K=V,K=V ...]

Each object's task-agnostic samples (the checkpoint's sampler settings, DDIM 10 by default) are
drawn once; every variant (``diffusion.*`` overrides) refines its own copy of them, so the
figures differ by the refinement alone. Per variant: mean Q1 (the metrics protocol), mean number
of links within the Q1 contact distance (1 cm), penetration (cm), eta_f and refined grasps per
second of the refinement. A study tool (``dextog evaluate`` gives the issue's figures).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import torch
import yaml

from dextog_dist.config import DiffusionConfig, _build
from dextog_dist.diffusion.refine import link_distances, refine
from dextog_dist.diffusion.train import load_checkpoint
from dextog_dist.grasp.metrics import grasp_q1
from dextog_dist.hand.model import HandModel
from dextog_dist.objects.library import resolve_object


def parse_variant(text: str, base: DiffusionConfig) -> tuple[str, DiffusionConfig]:
    name, _, body = text.partition(":")
    if not name:
        raise SystemExit(f"--variant {text!r}: give NAME:K=V,K=V (NAME: for the checkpoint's settings)")
    over = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in body.split(",") if kv)}
    merged = {**dataclasses.asdict(base), **over}
    return name, _build(DiffusionConfig, merged, "diffusion")  # validated as a config file would be


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--objects", nargs="+", required=True)
    ap.add_argument("-n", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variant", action="append", required=True)
    ap.add_argument("--sample-steps", type=int, help="DDIM steps of the samples (default: the checkpoint's)")
    ap.add_argument("--out", help="JSON of every figure")
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    hand = HandModel.from_name("shadow")
    model, _ = load_checkpoint(args.checkpoint, hand)
    variants = [parse_variant(v, model.cfg) for v in args.variant]
    rows = []
    g = torch.Generator().manual_seed(args.seed)
    for oid in args.objects:
        obj = resolve_object(oid)
        cloud = obj.surface_points(0.0, model.cfg.object_points, seed=args.seed)[0][0]
        with torch.no_grad():
            kw = model.cfg.sampling() | ({} if args.sample_steps is None else {"steps": args.sample_steps})
            pose = model.sample(cloud, args.n, None, generator=g, **kw)
        q = obj.joint_states(0.0, args.n)
        for name, cfg in variants:
            t = time.perf_counter()
            out, rep = refine(hand, obj, pose, cfg)
            sec = time.perf_counter() - t
            lp = hand.link_poses(out)
            with torch.no_grad():
                near = (link_distances(hand, obj, hand.collision_points(lp), q, 0.02) < 0.01).sum(-1).float()
            q1 = grasp_q1(hand, lp, obj, 0.0, penetration_cm=rep.pen_after_cm)
            rows.append({"object": oid, "variant": name, "q1": float(q1.mean()), "q1_pos": float((q1 > 0).float().mean()),
                         "contacts": float(near.mean()), "pen_cm": float(rep.pen_after_cm.mean()),
                         "eta_f": rep.eta_f_after, "per_s": args.n / sec})
            r = rows[-1]
            print(f"{oid:18s} {name:12s} Q1 {r['q1']:.3f} (>0 {r['q1_pos']:.2f})  contacts {r['contacts']:.1f}  "
                  f"pen {r['pen_cm']:.2f} cm  eta_f {r['eta_f']:.2f}  {r['per_s']:.0f}/s", flush=True)
    print("\n| variant | mean Q1 | Q1 > 0 | contacts | pen cm | eta_f |\n|---|---|---|---|---|---|")
    for name, _ in variants:
        sel = [r for r in rows if r["variant"] == name]
        mean = {k: sum(r[k] for r in sel) / len(sel) for k in ("q1", "q1_pos", "contacts", "pen_cm", "eta_f")}
        print(f"| {name} | {mean['q1']:.3f} | {mean['q1_pos']:.2f} | {mean['contacts']:.1f} | {mean['pen_cm']:.2f} | "
              f"{mean['eta_f']:.2f} |")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
