"""Sampling and training speed of every generator kind on this machine: DexDiffu (DDIM, the run's
settings) and the baselines GraspTTA-TOG, UniDexGrasp-TOG and the plain CVAE, at the config's
network size (untrained: the cost of sampling does not depend on the weights).

    python bench/bench_generators.py [--batch 256] [--config configs/local.yaml] [--repeat 3] [--no-save]

Sampling is each model's own ``sample`` (for the baselines: decoding and their contact-consistency
adaptation, ``diffusion.tta_steps`` steps); the common refinement that follows every generator is
timed by bench/bench_diffusion.py. Saved to bench/results/generators.json.
"""

from __future__ import annotations

import argparse

import torch
from _timing import Results, timed

from dextog_dist.config import load_config
from dextog_dist.diffusion.train import MODEL_KINDS, build_model
from dextog_dist.hand.model import HandModel
from dextog_dist.objects.model import ObjectModel


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--config", default="configs/local.yaml")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--kinds", nargs="+", default=list(MODEL_KINDS), choices=MODEL_KINDS)
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args()
    cfg = load_config(args.config, [])
    d = cfg.diffusion
    hand = HandModel.from_config(cfg.hand)
    bottle = ObjectModel.generated("bottle", 0)
    cloud = bottle.surface_points(0.0, d.object_points, seed=0)[0][0]
    from dextog_dist.language.encoder import TextEncoder

    text = TextEncoder.from_config(cfg.text).encode(["press the trigger of the spray bottle"])[0]
    res = Results("generators")
    B = args.batch
    for kind in args.kinds:
        torch.manual_seed(0)
        model = build_model(kind, hand, d, text.shape[0]).eval()
        g = torch.Generator().manual_seed(0)
        ms = timed(lambda: model.sample(cloud, B, text, generator=g, **d.sampling()), args.repeat, warmup=1)
        res.add(f"{kind}: sample, batch {B}", B / (ms / 1e3), "grasps/s")
        # one optimiser step on a batch of the training size (forward + backward of the loss)
        model.train()
        opt = torch.optim.Adam(model.parameters(), lr=1e-4)
        x0 = model.encode_pose(model.sample(cloud, d.batch, None, generator=g, **d.sampling()),
                               model.frame_origin(cloud[None]))
        pts = (cloud - model.frame_origin(cloud[None]))[None].expand(d.batch, -1, -1)
        emb = text.expand(d.batch, -1)

        def step():
            loss = model.loss(x0, pts, emb, generator=g)["loss"]
            opt.zero_grad()
            loss.backward()
            opt.step()

        ms = timed(step, args.repeat, warmup=1)
        res.add(f"{kind}: training, batch {d.batch}", d.batch / (ms / 1e3), "grasps/s")
        print(f"{kind}: " + ", ".join(f"{r['figure'].split(': ')[1]} {r['value']:.0f} {r['unit']}"
                                      for r in res.rows if r["figure"].startswith(kind + ":")), flush=True)
    if not args.no_save:
        res.save()


if __name__ == "__main__":
    main()
