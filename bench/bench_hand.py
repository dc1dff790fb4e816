"""Hand throughput on this machine: FK + surface cloud, and the hand signed distance.

    python bench/bench_hand.py [--hand shadow] [--batch 1024] [--points 2048] [--threads N]

Prints median wall-clock milliseconds over repeats (after warm-up), forward only and forward +
backward. Targets (2 CPU cores, fp32): FK + 1024-point cloud for 1024 poses <= 20 ms; signed
distance of 2048 points against 1024 hands <= 60 ms.
"""

from __future__ import annotations

import argparse
import platform

import torch
from _timing import Results, timed

from dextog_dist.hand.model import HandModel


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--compile-sdf", action="store_true", help="fuse the SDF tail with torch.compile")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    hand = HandModel.from_name(args.hand, compile_sdf=args.compile_sdf)
    g = torch.Generator().manual_seed(0)
    B = args.batch
    pose = hand.reference_pose(B)
    pose.qpos = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(B, hand.num_joints, generator=g)
    pose.rot6d = torch.randn(B, 6, generator=g)
    pose.trans = 0.05 * torch.randn(B, 3, generator=g)
    obj = 0.08 * torch.randn(args.points, 3, generator=g)  # object points, shared by all hands

    print(f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"threads {torch.get_num_threads()}, fp32, hand {args.hand}, batch {B}, compile_sdf {args.compile_sdf}")

    with torch.no_grad():
        t_fk = timed(lambda: hand.link_poses(pose), args.repeats)
        t_cloud = timed(lambda: hand.surface_points(hand.link_poses(pose)), args.repeats)
        link_T = hand.link_poses(pose)
        t_sdf = timed(lambda: hand.signed_distance(obj, link_T), args.repeats)
        t_self = timed(lambda: hand.self_penetration(link_T), args.repeats)

    def fk_cloud_backward():
        p = pose.clone()
        p.qpos = pose.qpos.clone().requires_grad_(True)
        hand.surface_points(hand.link_poses(p)).sum().backward()

    def sdf_backward():
        p = pose.clone()
        p.qpos = pose.qpos.clone().requires_grad_(True)
        torch.relu(-hand.signed_distance(obj, hand.link_poses(p))).sum().backward()

    t_cloud_bw = timed(fk_cloud_backward, max(3, args.repeats // 2))
    t_sdf_bw = timed(sdf_backward, max(3, args.repeats // 2))
    n_prim = len(hand.primitives)
    print(f"FK only ({len(hand.link_names)} links)              {t_fk:8.2f} ms")
    print(f"FK + {hand.surface_local.shape[0]}-point cloud               {t_cloud:8.2f} ms   (target <= 20)")
    print(f"FK + cloud, forward + backward       {t_cloud_bw:8.2f} ms")
    print(f"SDF {args.points} pts x {B} hands x {n_prim} prims  {t_sdf:8.2f} ms   (target <= 60)")
    print(f"FK + SDF + penetration, fwd + bwd    {t_sdf_bw:8.2f} ms")
    print(f"self-penetration ({hand.selfcol_local.shape[0]} pts)          {t_self:8.2f} ms")
    res = Results(f"hand_{args.hand}")
    res.add(f"FK, batch {B}", t_fk, "ms")
    res.add(f"FK + hand cloud, batch {B}", t_cloud, "ms", "<= 20 ms")
    res.add(f"hand SDF {args.points} pts x {B} hands", t_sdf, "ms", "<= 60 ms")
    res.add(f"FK + SDF + penetration fwd+bwd, batch {B}", t_sdf_bw, "ms")
    res.save()


if __name__ == "__main__":
    main()
