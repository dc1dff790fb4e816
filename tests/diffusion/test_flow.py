"""The conditional Glow: invertible, and its log-likelihood is the change of variables with the
Jacobian computed numerically."""

from __future__ import annotations

import torch

from dextog_dist.diffusion.flow import ConditionalGlow


def _random_flow(dim=5, cond_dim=3):
    torch.manual_seed(0)
    flow = ConditionalGlow(dim, cond_dim, steps=3, hidden=16).double()
    with torch.no_grad():  # away from the identity start: every part's log-determinant counts
        for p in flow.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return flow


def test_the_flow_inverts():
    flow = _random_flow()
    x, c = torch.randn(7, 5, dtype=torch.float64), torch.randn(7, 3, dtype=torch.float64)
    z, _ = flow(x, c)
    assert torch.allclose(flow.inverse(z, c), x, atol=1e-9)
    assert not torch.allclose(z, x, atol=1e-2)


def test_log_likelihood_is_the_change_of_variables_with_a_numerical_jacobian():
    flow = _random_flow()
    x, c = torch.randn(4, 5, dtype=torch.float64), torch.randn(4, 3, dtype=torch.float64)
    with torch.no_grad():
        lp = flow.log_prob(x, c)
    for i in range(4):
        f = lambda v: flow(v[None], c[i:i + 1])[0][0]  # noqa: E731
        eps, J = 1e-6, torch.zeros(5, 5, dtype=torch.float64)
        with torch.no_grad():
            for k in range(5):  # central differences, column by column
                e = torch.zeros(5, dtype=torch.float64)
                e[k] = eps
                J[:, k] = (f(x[i] + e) - f(x[i] - e)) / (2 * eps)
        with torch.no_grad():
            z = f(x[i])
            mu, log_sigma = (v[0] for v in flow.base(c[i:i + 1]))
        assert float(log_sigma.abs().max()) > 0.05  # a conditional base, not N(0, I)
        normal = torch.distributions.Normal(mu, log_sigma.exp())
        expected = normal.log_prob(z).sum() + torch.linalg.slogdet(J)[1]
        assert abs(float(lp[i] - expected)) < 1e-5


def test_a_fresh_flow_is_the_identity_and_samples_follow_the_temperature():
    flow = ConditionalGlow(4, 2, steps=2, hidden=8)
    with torch.no_grad():
        for lin in (s[1] for s in flow.steps):  # make the linear maps the identity too
            lin.L.zero_(), lin.U.zero_(), lin.log_s.zero_(), lin.sign.fill_(1.0), lin.P.copy_(torch.eye(4))
    x = flow.sample(torch.zeros(20000, 2), temperature=0.5, generator=torch.Generator().manual_seed(0))
    assert abs(float(x.std()) - 0.5) < 0.01
