"""Object geometry throughput: SDF queries, clouds, and the one-off build of an object.

    python bench/bench_objects.py [--families ...] [--queries 1000000]

Prints medians on this machine. Target (2 CPU cores): 1 million signed-distance queries in at
most 100 ms. Build times are measured in a fresh temporary cache (generation + SDF grids).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time

import torch
from _timing import Results, timed


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--families", nargs="+", default=["stapler", "spray_press", "spray_trigger", "bottle", "pen"])
    ap.add_argument("--queries", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    os.environ["DEXTOG_CACHE"] = tempfile.mkdtemp(prefix="dextog-bench-")
    from dextog_dist.objects.model import ObjectModel

    print(f"machine: {platform.machine()}, torch {torch.__version__}, threads {torch.get_num_threads()}, fp32")
    print(f"{'family':14s} {'build s':>8s} {'cells':>9s} {'sdf ms':>10s} {'fwd+bwd ms':>11s} {'cloud ms':>9s} {'partial ms':>10s}")
    g = torch.Generator().manual_seed(0)
    res = Results("objects")
    for fam in args.families:
        t = time.perf_counter()
        obj = ObjectModel.generated(fam, 0)
        grids = obj.sdf_grids()
        build = time.perf_counter() - t
        cells = sum(gr.grid.numel() for gr in grids.values())
        # Queries near the object, as a grasp optimiser asks them: surface points plus noise.
        B = 64
        surf, _ = obj.surface_points(0.0, args.queries // B)
        pts = (surf.expand(B, -1, -1) + 0.01 * torch.randn(B, surf.shape[1], 3, generator=g)).contiguous()
        q = torch.rand(B, generator=g) * obj.joint.upper
        with torch.no_grad():
            t_sdf = timed(lambda: obj.signed_distance(pts, q), args.repeats)
        p = pts.clone().requires_grad_(True)
        t_bw = timed(lambda: torch.relu(-obj.signed_distance(p, q)).sum().backward(), max(2, args.repeats // 2))
        t_cloud = timed(lambda: obj.surface_points(q[:16], 2048), args.repeats)
        t_part = timed(lambda: obj.partial_points(q[:4], (1.0, 0.3, 0.5), 2048), max(2, args.repeats // 2))
        print(f"{fam:14s} {build:8.2f} {cells:9d} {t_sdf:10.1f} {t_bw:11.1f} {t_cloud:9.1f} {t_part:10.1f}")
        res.add(f"object SDF, {B * (args.queries // B)} queries, {fam}", t_sdf, "ms", "<= 100 ms")
    print(f"(sdf: {B} x {args.queries // B} = {B * (args.queries // B)} points at random joint states; "
          "cloud: 16 states x 2048 points; partial: 4 states x 2048 points)")
    res.save()


if __name__ == "__main__":
    main()
