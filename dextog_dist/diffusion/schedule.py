"""The DDPM noise schedule and its samplers, as pure functions of the schedule's tensors.

x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps, t = 0 .. T-1 (t = 0 is the least noisy step).
``ddpm_step`` is ancestral sampling with the posterior variance beta~_t (Ho et al.);
``ddim_step`` is the DDIM update between any two steps (deterministic at eta = 0, with the
posterior's noise at eta = 1), so a few-step sampler walks a subsequence of the same schedule
the model was trained on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class Schedule:
    betas: torch.Tensor  # T
    alpha_bar: torch.Tensor  # T

    @property
    def T(self) -> int:
        return self.betas.shape[0]


def make_schedule(T: int, kind: str = "cosine", beta_start: float = 1e-4, beta_end: float = 0.02) -> Schedule:
    """Cosine (Nichol & Dhariwal: abar(s) = cos^2((s + 0.008) / 1.008 * pi / 2), betas capped at
    0.999) or linear betas. With T = 100 the cosine schedule ends at abar ~ 1e-5 (pure noise),
    which a linear 1e-4..0.02 schedule (abar_T ~ 0.36) does not."""
    if T <= 0:
        raise ValueError(f"the schedule needs T > 0 steps, got {T}")
    if kind == "cosine":
        s = torch.arange(T + 1, dtype=torch.float64) / T
        f = torch.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2
        betas = (1 - f[1:] / f[:-1]).clamp(max=0.999)
    elif kind == "linear":
        betas = torch.linspace(beta_start, beta_end, T, dtype=torch.float64)
    else:
        raise ValueError(f"unknown schedule {kind!r}: use 'cosine' or 'linear'")
    alpha_bar = torch.cumprod(1 - betas, 0)
    return Schedule(betas.float(), alpha_bar.float())


def q_sample(s: Schedule, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """Noise clean x0 (B,D) to steps t (B,)."""
    ab = s.alpha_bar.to(x0.device)[t][:, None]
    return ab.sqrt() * x0 + (1 - ab).sqrt() * noise


def predict_x0(s: Schedule, xt: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    ab = s.alpha_bar.to(xt.device)[t][:, None]
    return (xt - (1 - ab).sqrt() * eps) / ab.sqrt()


def ddpm_step(s: Schedule, xt: torch.Tensor, t: int, eps: torch.Tensor, generator: torch.Generator | None,
              clip_x0: float | torch.Tensor | None = None) -> torch.Tensor:
    """One ancestral step t -> t-1 (returns the mean, without noise, at t = 0). ``clip_x0``: a
    bound on |x0_hat|, one number or one per coordinate (D)."""
    ab = s.alpha_bar[t]
    ab_prev = s.alpha_bar[t - 1] if t > 0 else torch.tensor(1.0)
    beta = s.betas[t]
    x0 = (xt - (1 - ab).sqrt() * eps) / ab.sqrt()
    if clip_x0 is not None:
        x0 = torch.clamp(x0, -clip_x0, clip_x0)
    mean = (ab_prev.sqrt() * beta / (1 - ab)) * x0 + ((1 - beta).sqrt() * (1 - ab_prev) / (1 - ab)) * xt
    if t == 0:
        return mean
    var = beta * (1 - ab_prev) / (1 - ab)
    noise = torch.randn(xt.shape, generator=generator, dtype=xt.dtype).to(xt.device)
    return mean + var.sqrt() * noise


def ddim_step(s: Schedule, xt: torch.Tensor, t: int, t_prev: int, eps: torch.Tensor,
              clip_x0: float | torch.Tensor | None = None, eta: float = 0.0,
              generator: torch.Generator | None = None) -> torch.Tensor:
    """DDIM from step t to t_prev (< t; -1 means the clean sample). ``eta`` = 0 is the
    deterministic update; eta = 1 adds the posterior's noise (Song et al.'s sigma_t), which
    between neighbouring steps is exactly the DDPM ancestral step, and on a subsequence is a
    few-step stochastic sampler."""
    ab = s.alpha_bar[t]
    ab_prev = s.alpha_bar[t_prev] if t_prev >= 0 else torch.tensor(1.0)
    x0 = (xt - (1 - ab).sqrt() * eps) / ab.sqrt()
    if clip_x0 is not None:
        x0 = torch.clamp(x0, -clip_x0, clip_x0)
        eps = (xt - ab.sqrt() * x0) / (1 - ab).sqrt()
    if eta == 0.0 or t_prev < 0:
        return ab_prev.sqrt() * x0 + (1 - ab_prev).sqrt() * eps
    sigma = eta * ((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev)).sqrt()
    noise = torch.randn(xt.shape, generator=generator, dtype=xt.dtype).to(xt.device)
    return ab_prev.sqrt() * x0 + (1 - ab_prev - sigma ** 2).clamp(min=0).sqrt() * eps + sigma * noise


def timesteps(T: int, n: int) -> list[int]:
    """n steps from T-1 down to 0, evenly spaced (the DDIM subsequence; n = T gives all)."""
    if not 0 < n <= T:
        raise ValueError(f"sampling steps must be in 1..{T}, got {n}")
    return sorted({int(round(v)) for v in torch.linspace(T - 1, 0, n).tolist()}, reverse=True)
