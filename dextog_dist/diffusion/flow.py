"""A conditional Glow (Kingma & Dhariwal 2018) for UniDexGrasp's GraspGlow: an invertible map
from the grasp's translation and joints (given its rotation and the object and text features)
to a standard normal, with an exact log-likelihood by the change of variables.

Each step is actnorm -> an invertible linear map (LU-parameterised, so its log-determinant is
the sum of log|diag U|) -> an affine coupling whose scale and shift for one half come from the
other half and the condition. Written here in a small module: the stack's libraries have no
conditional flow, and a few dozen lines keep the log-determinants explicit and testable.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class _ActNorm(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.log_scale = nn.Parameter(torch.zeros(dim))
        self.bias = nn.Parameter(torch.zeros(dim))

    def forward(self, x):
        return (x + self.bias) * self.log_scale.exp(), self.log_scale.sum().expand(x.shape[0])

    def inverse(self, y):
        return y * (-self.log_scale).exp() - self.bias


class _InvLinear(nn.Module):
    """W = P L (U + diag(s)), P a fixed permutation, L unit lower, U strictly upper."""

    def __init__(self, dim: int, seed: int):
        super().__init__()
        g = torch.Generator().manual_seed(seed)
        w, _ = torch.linalg.qr(torch.randn(dim, dim, generator=g))
        P, L, U = torch.linalg.lu(w)
        self.register_buffer("P", P)
        self.register_buffer("sign", torch.sign(torch.diagonal(U)))
        self.register_buffer("lmask", torch.tril(torch.ones(dim, dim), -1))
        self.L = nn.Parameter(L)
        self.U = nn.Parameter(torch.triu(U, 1))
        self.log_s = nn.Parameter(torch.diagonal(U).abs().log())

    def weight(self):
        eye = torch.eye(self.L.shape[0], device=self.L.device)
        L = self.L * self.lmask + eye
        U = torch.triu(self.U, 1) + torch.diag(self.sign * self.log_s.exp())
        return self.P @ L @ U

    def forward(self, x):
        return x @ self.weight().T, self.log_s.sum().expand(x.shape[0])

    def inverse(self, y):
        return torch.linalg.solve(self.weight(), y.T).T


class _Coupling(nn.Module):
    def __init__(self, dim: int, cond_dim: int, hidden: int, clip: float):
        super().__init__()
        self.a = dim // 2
        self.clip = clip
        self.net = nn.Sequential(nn.Linear(self.a + cond_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(),
                                 nn.Linear(hidden, 2 * (dim - self.a)))
        nn.init.zeros_(self.net[-1].weight)  # starts as the identity
        nn.init.zeros_(self.net[-1].bias)

    def _st(self, xa, cond):
        raw_s, t = self.net(torch.cat((xa, cond), -1)).chunk(2, -1)
        return self.clip * torch.tanh(raw_s / self.clip), t

    def forward(self, x, cond):
        xa, xb = x[:, :self.a], x[:, self.a:]
        s, t = self._st(xa, cond)
        return torch.cat((xa, xb * s.exp() + t), -1), s.sum(-1)

    def inverse(self, y, cond):
        ya, yb = y[:, :self.a], y[:, self.a:]
        s, t = self._st(ya, cond)
        return torch.cat((ya, (yb - t) * (-s).exp()), -1)


class ConditionalGlow(nn.Module):
    """x (B,dim) given cond (B,cond_dim) <-> z ~ N(mu(c), diag sigma(c)^2). The base
    distribution is conditional too (zero-initialised: N(0, I) at the start), so that grasps of
    different conditions start from apart in latent space rather than only through the
    couplings: on two texts' grasps, a standard-normal base left the flow mixing their wrists."""

    def __init__(self, dim: int, cond_dim: int, steps: int = 8, hidden: int = 256, scale_clip: float = 3.0):
        super().__init__()
        self.dim = dim
        self.prior = nn.Linear(cond_dim, 2 * dim)
        nn.init.zeros_(self.prior.weight)
        nn.init.zeros_(self.prior.bias)
        self.steps = nn.ModuleList()
        for k in range(steps):
            self.steps.append(nn.ModuleList([_ActNorm(dim), _InvLinear(dim, seed=k),
                                             _Coupling(dim, cond_dim, hidden, scale_clip)]))

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """data -> (z, log|det dz/dx|) per sample."""
        logdet = x.new_zeros(x.shape[0])
        for norm, lin, coup in self.steps:
            x, a = norm(x)
            x, b = lin(x)
            x, c = coup(x, cond)
            logdet = logdet + a + b + c
        return x, logdet

    def inverse(self, z: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        for norm, lin, coup in reversed(self.steps):
            z = norm.inverse(lin.inverse(coup.inverse(z, cond)))
        return z

    def base(self, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (mu, log sigma) of the base Gaussian, each B,dim."""
        mu, log_sigma = self.prior(cond).chunk(2, -1)
        return mu, log_sigma.clamp(-5.0, 2.0)

    def log_prob(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        z, logdet = self(x, cond)
        mu, log_sigma = self.base(cond)
        u = (z - mu) * (-log_sigma).exp()
        return -0.5 * (u ** 2).sum(-1) - log_sigma.sum(-1) - 0.5 * self.dim * math.log(2 * math.pi) + logdet

    def sample(self, cond: torch.Tensor, temperature: float = 1.0,
               generator: torch.Generator | None = None) -> torch.Tensor:
        mu, log_sigma = self.base(cond)
        eps = torch.randn(cond.shape[0], self.dim, generator=generator).to(cond.device)
        return self.inverse(mu + log_sigma.exp() * temperature * eps, cond)
