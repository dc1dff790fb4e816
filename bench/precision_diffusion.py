"""How close a DexDiffu checkpoint's raw samples come to an object, against its training grasps.

    python bench/precision_diffusion.py --checkpoint CKPT --dataset DATASET --object bottle_000
        [-n 64] [--samplers ddim:10:0 ddim:10:1 ddpm:100:1] [--t 0 1 3 10 30]

Prints, for the dataset's grasps of the object and for n unrefined samples per sampler
(name:steps:eta): mean penetration (cm), mean fingertip and palm signed distance to the object
(cm; negative = inside), wrist distance from the object's vertical axis (cm). Then the one-step
denoising error: the grasps noised to step t (q_sample, 4 draws) and their clean pose predicted
in one step; mean wrist and fingertip distance (mm) to the clean grasp, for the noisy input and
for the prediction. The pose space (diffusion.trans_origin, trans_scale, rot_scale) and
diffusion.ddim_eta were chosen with this on an overfit model of 28 grasps
(docs/experiments/code-diffusion.md#e-pose-space).
"""

from __future__ import annotations

import argparse

import torch

from dextog_dist.dataset import read_dataset
from dextog_dist.diffusion import schedule as S
from dextog_dist.diffusion.train import load_checkpoint
from dextog_dist.grasp.metrics import penetration_depth_cm
from dextog_dist.hand.model import HandModel
from dextog_dist.objects.model import ObjectModel


def surface_stats(hand, obj, pose, centre: torch.Tensor) -> dict[str, float]:
    lp = hand.link_poses(pose)
    tips, _ = hand.fingertips(lp)
    palm, _ = hand.palm(lp)
    B = pose.batch_size[0]
    return {"pen_cm": float(penetration_depth_cm(hand, lp, obj, 0.0).mean()),
            "tip_cm": float(100 * obj.signed_distance(tips, 0.0).mean()),
            "palm_cm": float(100 * obj.signed_distance(palm.reshape(B, -1, 3), 0.0)[:, 0].mean()),
            "wrist_r_cm": float(100 * (pose.trans[:, :2] - centre[:2]).norm(dim=-1).mean())}


def one_step_errors(model, hand, pose, cloud, ts, draws: int = 4, seed: int = 0) -> list[tuple[int, float, float, float, float]]:
    """(t, wrist in, tips in, wrist out, tips out) in mm, averaged over grasps and draws."""
    B = pose.batch_size[0]
    x0, c = model.training_inputs(pose, cloud.expand(B, -1, -1))

    def metric(x):
        tips, _ = hand.fingertips(hand.link_poses(model.finish(x)))
        return model.poses(x).trans, tips

    tr0, tip0 = metric(x0)
    g = torch.Generator().manual_seed(seed)
    rows = []
    with torch.no_grad():
        obj_feat, text_feat = model.object_feature(c), model.text_feature(None, B)
        for t in ts:
            acc = torch.zeros(4)
            for _ in range(draws):
                tt = torch.full((B,), t)
                xt = S.q_sample(model.schedule, x0, tt, torch.randn(x0.shape, generator=g))
                xh = S.predict_x0(model.schedule, xt, tt, model.eps(xt, tt, obj_feat, text_feat, False))
                for k, x in enumerate((xt, xh)):
                    tr, tip = metric(x)
                    acc[2 * k] += 1000 * (tr - tr0).norm(dim=-1).mean()
                    acc[2 * k + 1] += 1000 * (tip - tip0).norm(dim=-1).mean()
            rows.append((t, *(acc / draws).tolist()))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--dataset", required=True, help="a dataset v1 folder with grasps of --object")
    ap.add_argument("--object", required=True)
    ap.add_argument("-n", type=int, default=64)
    ap.add_argument("--samplers", nargs="+", default=["ddim:10:0", "ddim:10:1", "ddpm:100:1"])
    ap.add_argument("--t", nargs="+", type=int, default=[0, 1, 3, 10, 30])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    hand = HandModel.from_name("shadow")
    model, meta = load_checkpoint(args.checkpoint, hand)
    ds = read_dataset(args.dataset)
    rec = ds.records(args.object)
    if rec is None:
        raise SystemExit(f"{args.dataset}: no grasps of {args.object}")
    obj = ObjectModel.load(ds.object_folder(args.object))
    cloud = obj.surface_points(0.0, model.cfg.object_points, seed=args.seed)[0][0]
    centre = (cloud.amax(0) + cloud.amin(0)) / 2
    cfg = model.cfg
    print(f"checkpoint {args.checkpoint}: step {meta['step']}, trans_origin {cfg.trans_origin}, "
          f"trans_scale {cfg.trans_scale}, rot_scale {cfg.rot_scale}; object {args.object}")
    print(f"{'grasps':16s} {'n':>4s} {'pen cm':>7s} {'tip cm':>7s} {'palm cm':>8s} {'wrist r cm':>10s}")

    def show(name, pose):
        s = surface_stats(hand, obj, pose, centre)
        print(f"{name:16s} {pose.batch_size[0]:4d} {s['pen_cm']:7.2f} {s['tip_cm']:7.2f} {s['palm_cm']:8.2f} {s['wrist_r_cm']:10.2f}")

    show("training", rec.pose)
    for spec in args.samplers:
        name, steps, eta = spec.split(":")
        pose = model.sample(cloud, args.n, None, sampler=name, steps=int(steps), eta=float(eta),
                            generator=torch.Generator().manual_seed(args.seed))
        show(spec, pose)
    print(f"\none-step denoising of the training grasps (mm): {'t':>3s} {'wrist in':>9s} {'tips in':>8s} "
          f"{'wrist out':>10s} {'tips out':>9s}")
    for t, wi, ti, wo, to in one_step_errors(model, hand, rec.pose, cloud, args.t, seed=args.seed):
        print(f"{'':47s} {t:3d} {wi:9.1f} {ti:8.1f} {wo:10.1f} {to:9.1f}")


if __name__ == "__main__":
    main()
