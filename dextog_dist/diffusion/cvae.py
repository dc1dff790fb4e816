"""A conditional VAE baseline (GraspTTA-TOG's generator without its ContactNet and test-time
adaptation: ``baselines.GraspTTA``) over the same normalised pose, conditioned on the same
object PointNet feature and the same text MLP (the text embedding in place of GraspTTA's
grasp-type code), trained and sampled through the same commands.

Encoder q(z | x0, c) and decoder p(x0 | z, c) are residual MLPs (the Diffu Units, which
re-read the condition at every block). Loss = pose MSE + lambda_R * hand-cloud reconstruction
(the same L_R as DexDiffu, unweighted: no noise amplification here) + cvae_kl_weight * KL.
Sampling draws z ~ N(0, I); no text means the null text embedding (trained by the same
condition dropout), so task-agnostic sampling works the same way as DexDiffu's.
"""

from __future__ import annotations

import torch
from torch import nn

from dextog_dist.config import DiffusionConfig
from dextog_dist.diffusion.model import GraspGenerator
from dextog_dist.diffusion.networks import DiffuUnit
from dextog_dist.pose import GraspPose


class _ResidualMLP(nn.Module):
    def __init__(self, in_dim: int, out_dim: int, cond_dim: int, hidden: int, units: int):
        super().__init__()
        self.inp = nn.Linear(in_dim, hidden)
        self.units = nn.ModuleList(DiffuUnit(hidden, cond_dim) for _ in range(units))
        self.out = nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, out_dim))

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.inp(x)
        for u in self.units:
            h = u(h, cond)
        return self.out(h)


class GraspCVAE(GraspGenerator):
    def __init__(self, hand, cfg: DiffusionConfig, text_dim: int):
        super().__init__(hand, cfg, text_dim)
        cond = cfg.point_feature + cfg.text_feature
        self.cond_norm = nn.LayerNorm(cond)
        self.encoder = _ResidualMLP(self.D, 2 * cfg.cvae_latent, cond, cfg.hidden, max(1, cfg.units // 2))
        self.decoder = _ResidualMLP(cfg.cvae_latent, self.D, cond, cfg.hidden, cfg.units)

    def loss(self, x0: torch.Tensor, object_points: torch.Tensor, text_emb: torch.Tensor | None,
             generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        B, dev = x0.shape[0], x0.device
        drop = (torch.rand(B, generator=generator) < self.cfg.uncond_prob).to(dev)
        c = self.cond_norm(torch.cat((self.object_feature(object_points), self.text_feature(text_emb, B, drop)), -1))
        mu, logvar = self.encoder(x0, c).chunk(2, -1)
        logvar = logvar.clamp(-10, 10)
        z = mu + (0.5 * logvar).exp() * torch.randn(mu.shape, generator=generator).to(dev)
        x_hat = self.decoder(z, c)
        l_pose = ((x_hat - x0) ** 2).mean()
        kl = (-0.5 * (1 + logvar - mu ** 2 - logvar.exp()).sum(-1)).mean()
        out = {"loss_pose": l_pose, "loss_kl": kl}
        total = l_pose + self.cfg.cvae_kl_weight * kl
        if self.cfg.lambda_r > 0:
            out["loss_r"] = self.recon_loss(x_hat, x0)
            total = total + self.cfg.lambda_r * out["loss_r"]
        out["loss"] = total
        return out

    @torch.no_grad()
    def sample(self, object_points: torch.Tensor, n: int, text_emb: torch.Tensor | None = None,
               sampler: str | None = None, steps: int | None = None, guidance: float | None = None,
               generator: torch.Generator | None = None, clip_x0: float = 1.2, eta: float | None = None) -> GraspPose:
        """n grasps for one object cloud; ``sampler``, ``steps``, ``guidance`` and ``eta`` are accepted for
        the common interface and ignored (one decoder pass)."""
        x, origin, _ = self.decode(object_points, n, text_emb, generator, clip_x0)
        return self.finish(x, origin)

    def decode(self, object_points: torch.Tensor, n: int, text_emb: torch.Tensor | None,
               generator: torch.Generator | None, clip_x0: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """n decoder samples in network space, clamped -> (x n,D, frame origin 3, the bound D)."""
        dev, obj_feat, text_feat, origin = self._conditions(object_points, n, text_emb)
        c = self.cond_norm(torch.cat((obj_feat, text_feat), -1))
        z = torch.randn(n, self.cfg.cvae_latent, generator=generator).to(dev)
        b = self.x0_bounds(clip_x0).to(dev)
        return torch.clamp(self.decoder(z, c), -b, b), origin, b
