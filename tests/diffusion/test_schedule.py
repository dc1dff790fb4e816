"""The noise schedule and samplers on analytic cases."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.diffusion import schedule as S


@pytest.mark.parametrize("kind", ["cosine", "linear"])
def test_schedule_is_decreasing_and_cosine_reaches_noise(kind):
    s = S.make_schedule(100, kind)
    assert s.T == 100 and (s.betas > 0).all() and (s.betas < 1).all()
    assert (s.alpha_bar[1:] < s.alpha_bar[:-1]).all()
    if kind == "cosine":
        assert s.alpha_bar[-1] < 1e-3 and s.alpha_bar[0] > 0.99
    else:  # the linear 1e-4..0.02 schedule over 100 steps keeps much of the signal
        assert abs(float(s.alpha_bar[-1]) - float(torch.prod(1 - torch.linspace(1e-4, 0.02, 100)))) < 1e-5


def test_q_sample_has_the_stated_moments():
    s = S.make_schedule(100)
    g = torch.Generator().manual_seed(0)
    x0 = torch.full((20000, 2), 2.0)
    t = torch.full((20000,), 50)
    xt = S.q_sample(s, x0, t, torch.randn(x0.shape, generator=g))
    ab = float(s.alpha_bar[50])
    assert abs(float(xt.mean()) - 2.0 * ab ** 0.5) < 0.02
    assert abs(float(xt.var()) - (1 - ab)) < 0.02


def test_ddim_with_the_true_noise_recovers_x0_in_one_jump_and_in_many():
    s = S.make_schedule(100)
    g = torch.Generator().manual_seed(1)
    x0, noise = torch.randn(8, 5, generator=g), torch.randn(8, 5, generator=g)
    xt = S.q_sample(s, x0, torch.full((8,), 99), noise)
    assert torch.allclose(S.ddim_step(s, xt, 99, -1, noise), x0, atol=1e-3)
    x, ts = xt, S.timesteps(100, 10)
    for i, t in enumerate(ts):  # eps of x_t along the deterministic path stays the same noise
        x = S.ddim_step(s, x, t, ts[i + 1] if i + 1 < len(ts) else -1, noise)
    assert torch.allclose(x, x0, atol=1e-3)
    assert ts[0] == 99 and ts[-1] == 0 and len(ts) == 10


def test_ddpm_last_step_is_the_posterior_mean_without_noise():
    s = S.make_schedule(100)
    x0, noise = torch.randn(4, 3), torch.randn(4, 3)
    x1 = S.q_sample(s, x0, torch.zeros(4, dtype=torch.long), noise)
    out = S.ddpm_step(s, x1, 0, noise, torch.Generator().manual_seed(0))
    assert torch.allclose(out, x0, atol=1e-4)


def test_ddim_with_eta_one_between_neighbours_is_the_ddpm_step():
    """eta = 1 between neighbouring steps is the ancestral step: same mean, same variance, and
    with the same random draws the same sample; on a subsequence its noise is still bounded by
    the target level (sigma^2 <= 1 - alpha_bar_prev)."""
    s = S.make_schedule(100)
    xt, eps = torch.randn(64, 5), torch.randn(64, 5)
    for t in (1, 10, 50, 99):
        a = S.ddim_step(s, xt, t, t - 1, eps, eta=1.0, generator=torch.Generator().manual_seed(t))
        b = S.ddpm_step(s, xt, t, eps, torch.Generator().manual_seed(t))
        assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)
    det = S.ddim_step(s, xt, 50, 39, eps)
    draws = torch.stack([S.ddim_step(s, xt, 50, 39, eps, eta=1.0, generator=torch.Generator().manual_seed(k))
                         for k in range(200)])
    ab, ab_prev = s.alpha_bar[50], s.alpha_bar[39]
    sigma2 = (1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev)
    assert 0 < sigma2 < 1 - ab_prev
    assert abs(float(draws.var(0).mean()) - float(sigma2)) < 0.15 * float(sigma2)
    assert not torch.allclose(draws.mean(0), det, atol=1e-3)  # the eps term shrinks as noise is added


def test_bad_schedule_arguments_fail_clearly():
    with pytest.raises(ValueError, match="unknown schedule"):
        S.make_schedule(10, "sigmoid")
    with pytest.raises(ValueError, match="sampling steps"):
        S.timesteps(10, 11)
