"""Implicit-PDF over SO(3) (Murphy et al., ICML 2021), UniDexGrasp's rotation stage: a network
scores (condition, rotation) pairs; normalised over a grid of rotations spread uniformly on
SO(3), the scores are a density. Densities here are with respect to the Haar measure scaled
to total 1 (so the uniform density is 1 everywhere): with a grid of M rotations,
log p(R | c) = f(c, R) - logsumexp_grid f + log M.

Training (as IPDF): the ground-truth rotation among fresh uniform rotations, cross-entropy on
its index. Sampling: a grid rotation drawn by its probability, turned by a small random
rotation within its cell (the grid is discrete, the density is not). The grid is uniform
random rotations from a fixed seed (equal volume per point in expectation) rather than
IPDF's HEALPix-based grid, which needs a library the stack does not have.
"""

from __future__ import annotations

import math

import pytorch_kinematics.transforms as T
import torch
from torch import nn


def uniform_rotations(n: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """n rotations uniform on SO(3) (Haar): normalised 4-d Gaussians as quaternions (seeded by
    ``generator``, which pytorch_kinematics' random_rotations does not take)."""
    q = torch.randn(n, 4, generator=generator)
    return T.quaternion_to_matrix(q / q.norm(dim=-1, keepdim=True))


def axis_angle_to_matrix(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """...,3 unit axes and ... angles -> ...,3,3."""
    return T.quaternion_to_matrix(T.axis_angle_to_quaternion(axis * angle[..., None]))


class IPDF(nn.Module):
    """f(c, R): B,C conditions and B,M,3,3 rotations -> B,M scores."""

    # A grid of 65536 rotations (nearest-neighbour spacing ~0.1 rad; IPDF evaluates on ~2.4M):
    # on 4096 (~0.2 rad), peaks fitted to few rotations fell between grid points, and sampling by
    # the grid missed them. One condition scores the whole grid in ~0.1 s on 2 cores; training
    # never touches it.
    def __init__(self, cond_dim: int, hidden: int = 256, freqs: int = 2, grid: int = 65536, seed: int = 0):
        super().__init__()
        self.freqs = freqs
        # The condition scales and shifts the rotation's features (FiLM) rather than only being
        # added to them (IPDF's first layer): a text can then move a mode without deep layers.
        self.cond = nn.Linear(cond_dim, 2 * hidden)
        self.rot = nn.Linear(9 * (1 + 2 * freqs), hidden)
        self.net = nn.Sequential(nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, 1))
        self.register_buffer("grid", uniform_rotations(grid, torch.Generator().manual_seed(seed)), persistent=False)

    def _encode(self, R: torch.Tensor) -> torch.Tensor:
        """The nine entries, with sines and cosines of 2^k times each. No factor pi: entries
        span [-1, 1], and sin / cos of pi r cannot tell r = 1 from r = -1 (a rotation from its
        half-turned twin: seen as a spurious mode half a turn from the data)."""
        r = R.flatten(-2)
        a = r[..., None] * (2.0 ** torch.arange(self.freqs, device=R.device))
        return torch.cat((r, a.sin().flatten(-2), a.cos().flatten(-2)), -1)

    def forward(self, cond: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
        scale, shift = self.cond(cond)[:, None].chunk(2, -1)
        return self.net(self.rot(self._encode(R)) * (1 + scale) + shift)[..., 0]

    def log_density(self, cond: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
        """B,C and B,M,3,3 -> B,M log densities (Haar measure of total 1)."""
        g = self(cond, self.grid.to(cond.device).expand(cond.shape[0], -1, -1, -1))
        return self(cond, R) - torch.logsumexp(g, -1, keepdim=True) + math.log(self.grid.shape[0])

    def nll(self, cond: torch.Tensor, R: torch.Tensor, queries: int = 256,
            generator: torch.Generator | None = None, smooth: float = 0.1) -> torch.Tensor:
        """Mean negative log density of B ground-truth rotations R (B,3,3), estimated against
        ``queries - 1`` fresh uniform rotations each (IPDF's training loss). ``smooth`` (rad):
        each target is first turned by a random rotation of about that angle, so the density
        learnt is the data's smoothed by a kernel of that width: on few rotations, an unsmoothed
        fit grew peaks too narrow for the sampling grid to find."""
        B = R.shape[0]
        if smooth > 0:  # the target turned by a small random rotation: a density no sharper than the grid
            axis = torch.randn(B, 3, generator=generator).to(R.device)
            angle = torch.randn(B, generator=generator).to(R.device).abs() * smooth
            R = axis_angle_to_matrix(axis / axis.norm(dim=-1, keepdim=True), angle) @ R
        other = uniform_rotations(B * (queries - 1), generator).to(R.device).reshape(B, queries - 1, 3, 3)
        logits = self(cond, torch.cat((R[:, None], other), 1))
        return (torch.logsumexp(logits, -1) - logits[:, 0] - math.log(queries)).mean()

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, n: int, generator: torch.Generator | None = None,
               jitter: float = 0.05) -> torch.Tensor:
        """n rotations (n,3,3) for one condition (1,C): grid points by probability, each turned
        about a random axis by an angle uniform in [0, ``jitter``] rad (about the grid's spacing)."""
        grid = self.grid.to(cond.device)
        p = torch.softmax(self(cond, grid[None])[0], -1)
        idx = torch.multinomial(p.cpu(), n, replacement=True, generator=generator).to(cond.device)
        axis = torch.randn(n, 3, generator=generator).to(cond.device)
        axis = axis / axis.norm(dim=-1, keepdim=True)
        angle = torch.rand(n, generator=generator).to(cond.device) * jitter
        return axis_angle_to_matrix(axis, angle) @ grid[idx]
