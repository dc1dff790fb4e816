"""DexDiffu's networks: PointNet encoders, the text MLP, the timestep embedding, Diffu Units.

Shapes follow the paper (section III): object cloud N1 x 4 (xyz + a 0 flag) and hand cloud
N2 x 4 (xyz + a 1 flag) each through a PointNet to 128-d; the frozen sentence embedding through
a 3-layer MLP to 256-d; the denoiser is a stack of residual "Diffu Units", each of which
concatenates the running pose feature with all conditions, so every block sees them directly.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from dextog_dist.config import POINT_ACTIVATIONS

# Points per PointNet chunk (32 hand clouds of 256, 8 object clouds of 1024): the widest
# layer's 8192 x 256 floats (8 MB) stay in the last-level cache; make it smaller on a CPU with
# less cache (docs/experiments/code-diffusion.md#e-point-chunk).
_POINT_CHUNK = 8192


class PointNet(nn.Module):
    """Shared per-point MLP + max pool + a linear head: B,N,C -> B,out. The per-point layers are
    Linear on the last axis (one GEMM over B*N points), several times faster on CPU than the
    equivalent Conv1d(k=1).

    ``activation`` "relu" (PointNet's own, the default) is monotone, so the last per-point
    activation commutes with the max pool and runs on B,C instead of B,N,C: the widest layer's
    activation is the largest elementwise cost of the encoder (the hand encoder runs it on
    B x 256 points at every denoising step). "silu" is kept for checkpoints trained with it.
    """

    def __init__(self, in_dim: int = 4, out_dim: int = 128, widths: tuple[int, ...] = (64, 128, 256),
                 activation: str = "relu"):
        super().__init__()
        if activation not in POINT_ACTIVATIONS:
            raise ValueError(f"unknown PointNet activation {activation!r}: use one of {POINT_ACTIVATIONS}")
        self.activation = activation
        act = (lambda: nn.ReLU(inplace=True)) if activation == "relu" else nn.SiLU
        layers, c = [], in_dim
        for i, w in enumerate(widths):
            layers.append(nn.Linear(c, w))
            if i + 1 < len(widths) or activation != "relu":
                layers.append(act())
            c = w
        self.mlp = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.LayerNorm(c), nn.Linear(c, out_dim), nn.SiLU(), nn.Linear(out_dim, out_dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        # Clouds go through in chunks of about _POINT_CHUNK points: the per-point activations
        # of a whole batch (1024 x 256 x 256 floats for the hand encoder) stream through memory
        # several times (bias, activation, pool), a chunk of them stays in cache.
        B, N = points.shape[0], points.shape[-2]
        step = max(1, _POINT_CHUNK // max(N, 1))
        pooled = torch.cat([self.mlp(points[s:s + step]).amax(-2) for s in range(0, B, step)]) if B > step \
            else self.mlp(points).amax(-2)
        if self.activation == "relu":  # max(relu(z)) == relu(max(z))
            pooled = torch.relu(pooled)
        return self.head(pooled)


def with_flag(points: torch.Tensor, flag: float) -> torch.Tensor:
    """B,N,3 -> B,N,4 with a constant last channel (0 object, 1 hand: the paper's source flag)."""
    return torch.cat((points, torch.full_like(points[..., :1], flag)), -1)


class TextMLP(nn.Module):
    def __init__(self, in_dim: int, out_dim: int = 256):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(in_dim, out_dim), nn.SiLU(), nn.Linear(out_dim, out_dim), nn.SiLU(),
                                 nn.Linear(out_dim, out_dim))

    def forward(self, emb: torch.Tensor) -> torch.Tensor:
        return self.net(emb)


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """B integer steps -> B,dim sinusoids (transformer positional encoding)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    a = t.float()[:, None] * freqs[None]
    out = torch.cat((a.cos(), a.sin()), -1)
    return torch.nn.functional.pad(out, (0, dim % 2))


class DiffuUnit(nn.Module):
    """x <- x + MLP([LN(x), cond]): a residual block that re-reads every condition."""

    def __init__(self, hidden: int, cond_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(hidden)
        self.net = nn.Sequential(nn.Linear(hidden + cond_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden))

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return x + self.net(torch.cat((self.norm(x), cond), -1))


class Denoiser(nn.Module):
    """(x_t, t, object feature, hand feature, text feature) -> predicted noise, all B-batched."""

    def __init__(self, pose_dim: int, cond_dim: int, hidden: int = 512, units: int = 4, time_dim: int = 128):
        super().__init__()
        self.time_dim = time_dim
        # The conditions come from different encoders at different scales: normalise them
        # together once, so no single one dominates the blocks' inputs.
        self.cond_norm = nn.LayerNorm(cond_dim)
        self.time = nn.Sequential(nn.Linear(time_dim, time_dim), nn.SiLU(), nn.Linear(time_dim, time_dim))
        self.inp = nn.Linear(pose_dim, hidden)
        self.units = nn.ModuleList(DiffuUnit(hidden, cond_dim + time_dim) for _ in range(units))
        self.out = nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, pose_dim))
        nn.init.zeros_(self.out[1].weight)  # start as "predict zero noise": stable first steps
        nn.init.zeros_(self.out[1].bias)

    def forward(self, xt: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        c = torch.cat((self.cond_norm(cond), self.time(timestep_embedding(t, self.time_dim))), -1)
        h = self.inp(xt)
        for u in self.units:
            h = u(h, c)
        return self.out(h)
