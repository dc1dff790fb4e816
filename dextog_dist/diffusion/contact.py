"""Contact maps, ContactNet and contact-consistency test-time adaptation (GraspTTA, Jiang et
al. ICCV 2021), for the two baselines (``grasptta``, ``unidexgrasp``).

- ``contact_map``: each object point's contact value from its distance d to the nearest hand
  point, 2 - 2 sigmoid(s d) (1 on the hand, 0.5 at d = ln 3 / s, about 1 cm at s = 100 1/m,
  -> 0 far away). Differentiable in the hand points: the map a pose actually makes.
- ``ContactNet``: the map a good grasp *should* make, predicted from the object cloud and the
  hand cloud of a candidate pose (a PointNet segmentation net over the joint cloud, the source
  flag telling object from hand points). Trained on data grasps perturbed in pose space against
  the clean grasp's map, so a near-miss maps to where its contacts belong.
- ``adapt``: GraspTTA's test-time adaptation: gradient steps on the pose that bring the map the
  pose makes to ContactNet's prediction for it (ContactNet's output is a fixed target per step,
  as in GraspTTA's self-consistency loss). Penetration is left to the common refinement stage
  (``diffusion.refine``) that every generator's samples go through.
"""

from __future__ import annotations

import torch
from torch import nn

from dextog_dist.diffusion.networks import with_flag


def contact_map(object_points: torch.Tensor, hand_points: torch.Tensor, scale: float) -> torch.Tensor:
    """B,N1,3 object and B,N2,3 hand points (metres) -> B,N1 contact values in (0, 1]."""
    # The nearest hand point found without gradients, the distance to it with them: the same
    # values and gradients as a min over the full distance matrix, without back-propagating
    # through B x N1 x N2 distances (most of the adaptation's time and memory when it did).
    with torch.no_grad():
        nn_idx = torch.cdist(object_points, hand_points).argmin(-1)
    nearest = torch.gather(hand_points, 1, nn_idx[..., None].expand(-1, -1, 3))
    d = (object_points - nearest).norm(dim=-1)
    return 2.0 - 2.0 * torch.sigmoid(scale * d)


def contact_points(object_points: torch.Tensor, n: int) -> torch.Tensor:
    """The first n points of ...,N,3 clouds (surface samples in random order: a random subset),
    the object points that contact maps, ContactNet and the adaptation use."""
    return object_points[..., :n, :]


class ContactNet(nn.Module):
    """(object cloud B,N1,3, hand cloud B,N2,3, both in units of trans_scale) -> B,N1 in (0, 1).
    Narrow (64 per point) on purpose: it runs at every adaptation step on every sample's
    N1 + N2 points, and at 128 wide it was ~90% of GraspTTA-TOG's sampling time."""

    def __init__(self, width: int = 64):
        super().__init__()
        self.local = nn.Sequential(nn.Linear(4, width // 2), nn.SiLU(), nn.Linear(width // 2, width), nn.SiLU())
        self.point = nn.Linear(width, 2 * width)  # per point, then max-pooled over the joint cloud
        self.glob = nn.Sequential(nn.SiLU(), nn.Linear(2 * width, 2 * width))
        self.head = nn.Sequential(nn.Linear(3 * width, width), nn.SiLU(), nn.Linear(width, 1))

    def forward(self, object_points: torch.Tensor, hand_points: torch.Tensor) -> torch.Tensor:
        n1 = object_points.shape[-2]
        pts = torch.cat((with_flag(object_points, 0.0), with_flag(hand_points, 1.0)), -2)
        f = self.local(pts)
        g = self.glob(self.point(f).amax(-2))[:, None].expand(-1, n1, -1)
        return torch.sigmoid(self.head(torch.cat((f[:, :n1], g), -1))[..., 0])


def contact_loss(model, x0: torch.Tensor, object_points: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """ContactNet's training loss on a batch: the hand cloud of each grasp perturbed by
    ``cfg.contact_train_noise`` (network units) in, the clean grasp's map as the target.
    ``object_points``: B,N1,3 in the network frame (metres)."""
    cfg = model.cfg
    object_points = contact_points(object_points, cfg.contact_points)
    noise = torch.randn(x0.shape, generator=generator).to(x0.device) * cfg.contact_train_noise
    with torch.no_grad():
        target = contact_map(object_points, model.hand_cloud(x0), cfg.contact_scale)
        hand = model.hand_cloud(x0 + noise)
    pred = model.contactnet(object_points / cfg.trans_scale, hand / cfg.trans_scale)
    return ((pred - target) ** 2).mean()


def consistency(model, x: torch.Tensor, object_points: torch.Tensor) -> torch.Tensor:
    """B: each pose's TTA objective, the mean squared gap between the map it makes and
    ContactNet's prediction for it (held fixed). ``object_points``: B,N1,3 network frame."""
    s = model.cfg.trans_scale
    hand = model.hand_cloud(x)
    with torch.no_grad():
        target = model.contactnet(object_points / s, hand.detach() / s)
    return ((contact_map(object_points, hand, model.cfg.contact_scale) - target) ** 2).mean(-1)


def adapt(model, x: torch.Tensor, object_points: torch.Tensor, steps: int, lr: float) -> tuple[torch.Tensor, dict]:
    """``steps`` Adam steps on network-space poses x (B,D) lowering ``consistency``; each pose
    keeps its best iterate. -> (poses, {"before", "after"}: B objectives)."""
    if steps <= 0:
        return x, {}
    obj = contact_points(object_points, model.cfg.contact_points).expand(x.shape[0], -1, -1)
    best = x.detach().clone()
    with torch.enable_grad():
        v = x.detach().clone().requires_grad_(True)
        opt = torch.optim.Adam([v], lr=lr)
        for i in range(steps + 1):  # the objective at every iterate, the last one's too
            e = consistency(model, v, obj)
            with torch.no_grad():
                if i == 0:
                    first, best_e = e.detach().clone(), e.detach().clone()
                better = e < best_e
                best[better], best_e[better] = v.detach()[better], e.detach()[better]
            if i == steps:
                break
            opt.zero_grad()
            e.sum().backward()
            opt.step()
    return best, {"before": first, "after": best_e}
