"""The implicit PDF over SO(3): a density that integrates to one, training that concentrates
it on the data rotation, samples where the density is."""

from __future__ import annotations

import math

import torch

from dextog_dist.diffusion.ipdf import IPDF, axis_angle_to_matrix, uniform_rotations


def _angle(A, B):
    return torch.arccos(((A.transpose(-1, -2) @ B).diagonal(dim1=-2, dim2=-1).sum(-1).clamp(-1, 3) - 1) / 2)


def test_uniform_rotations_are_rotations_spread_as_haar():
    R = uniform_rotations(20000, torch.Generator().manual_seed(0))
    assert torch.allclose(R @ R.transpose(-1, -2), torch.eye(3).expand_as(R), atol=1e-5)
    assert torch.allclose(torch.linalg.det(R), torch.ones(len(R)), atol=1e-5)
    # Haar: the angle to the identity has density (1 - cos a) / pi on [0, pi], mean pi/2 + 2/pi
    a = _angle(torch.eye(3), R)
    assert abs(float(a.mean()) - (math.pi / 2 + 2 / math.pi)) < 0.01


def test_the_density_integrates_to_one_over_so3():
    torch.manual_seed(0)
    m = IPDF(cond_dim=4, hidden=32, grid=8192)
    with torch.no_grad():  # a far from uniform density
        for p in m.parameters():
            p.mul_(3.0)
    c = torch.randn(2, 4)
    R = uniform_rotations(20000, torch.Generator().manual_seed(1)).expand(2, -1, -1, -1)
    dens = m.log_density(c, R).exp()
    assert float(dens.std()) > 0.5  # not the uniform density
    # a Monte Carlo integral over the Haar measure (of total 1) from fresh uniform rotations
    assert torch.allclose(dens.mean(-1), torch.ones(2), atol=0.06)


def test_training_concentrates_the_density_on_the_data_rotation():
    torch.manual_seed(0)
    m = IPDF(cond_dim=2, hidden=64, grid=4096)
    target = axis_angle_to_matrix(torch.tensor([0.0, 0.6, 0.8]), torch.tensor(1.1))
    c = torch.tensor([[1.0, -1.0]])
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    g = torch.Generator().manual_seed(0)
    for _ in range(300):
        loss = m.nll(c.expand(16, -1), target.expand(16, 3, 3), queries=64, generator=g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(m.log_density(c, target[None, None])) > math.log(20)  # 20x the uniform density
    s = m.sample(c, 200, generator=torch.Generator().manual_seed(2))
    assert float(_angle(target, s).median()) < 0.5
