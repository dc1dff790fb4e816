"""The paper's two baselines, each with a text embedding for task-oriented grasping, on the same
pose space, object encoder, text MLP and commands as DexDiffu (``dextog train --kind``):

- ``GraspTTA`` (GraspTTA-TOG; Jiang et al., ICCV 2021): the CVAE generator (``cvae.GraspCVAE``)
  plus ContactNet, and test-time adaptation of each sample towards contact consistency
  (``contact.adapt``).
- ``UniDexGrasp`` (UniDexGrasp-TOG; Xu et al., CVPR 2023): the wrist rotation from an
  implicit PDF over SO(3) (``ipdf.IPDF``), then translation and joints from a conditional
  normalizing flow given that rotation (GraspGlow: ``flow.ConditionalGlow``), then the same
  ContactNet adaptation. Object and text condition every stage.

Adapted to this project: the Shadow hand in rot6d + translation + 22 joints (network units of
``GraspGenerator``); the object cloud is not re-canonicalised by the sampled rotation (the flow
reads the rotation as a condition instead); the common refinement stage (penetration, table,
task rule) follows every generator's samples, as it does DexDiffu's.
"""

from __future__ import annotations

import torch
from torch import nn

from dextog_dist.config import DiffusionConfig
from dextog_dist.diffusion.contact import ContactNet, adapt, contact_loss
from dextog_dist.diffusion.cvae import GraspCVAE
from dextog_dist.diffusion.flow import ConditionalGlow
from dextog_dist.diffusion.ipdf import IPDF
from dextog_dist.diffusion.model import GraspGenerator
from dextog_dist.pose import GraspPose, matrix_to_rot6d, rot6d_to_matrix


def _network_cloud(object_points: torch.Tensor, origin: torch.Tensor, dev) -> torch.Tensor:
    """The sampling cloud (N,3 or 1,N,3, object frame) as 1,N,3 in the network frame."""
    pts = object_points if object_points.dim() == 3 else object_points[None]
    return pts.to(dev) - origin


class GraspTTA(GraspCVAE):
    def __init__(self, hand, cfg: DiffusionConfig, text_dim: int):
        super().__init__(hand, cfg, text_dim)
        self.contactnet = ContactNet()

    def loss(self, x0, object_points, text_emb, generator=None):
        out = super().loss(x0, object_points, text_emb, generator)
        out["loss_contact"] = contact_loss(self, x0, object_points, generator)
        out["loss"] = out["loss"] + out["loss_contact"]
        return out

    @torch.no_grad()
    def sample(self, object_points, n, text_emb=None, sampler=None, steps=None, guidance=None, generator=None,
               clip_x0: float = 1.2, eta=None) -> GraspPose:
        """The CVAE's decoder, then ``cfg.tta_steps`` of contact-consistency adaptation; the
        diffusion sampling keywords are accepted for the common interface and ignored."""
        x, origin, b = self.decode(object_points, n, text_emb, generator, clip_x0)
        x, _ = adapt(self, x, _network_cloud(object_points, origin, x.device), self.cfg.tta_steps, self.cfg.tta_lr)
        return self.finish(torch.clamp(x, -b, b), origin)


class UniDexGrasp(GraspGenerator):
    def __init__(self, hand, cfg: DiffusionConfig, text_dim: int):
        super().__init__(hand, cfg, text_dim)
        cond = cfg.point_feature + cfg.text_feature
        self.cond_norm = nn.LayerNorm(cond)
        self.ipdf = IPDF(cond, hidden=cfg.hidden // 2)
        # GraspGlow: translation (3) and joints given the rotation matrix (9) and the condition
        self.flow = ConditionalGlow(self.D - 6, cond + 9, steps=cfg.flow_steps, hidden=cfg.hidden // 2)
        self.contactnet = ContactNet()

    def _rotation(self, x: torch.Tensor) -> torch.Tensor:
        return rot6d_to_matrix(x[:, 3:9] / self.cfg.rot_scale)

    def loss(self, x0, object_points, text_emb, generator=None):
        B, dev = x0.shape[0], x0.device
        drop = (torch.rand(B, generator=generator) < self.cfg.uncond_prob).to(dev)
        c = self.cond_norm(torch.cat((self.object_feature(object_points), self.text_feature(text_emb, B, drop)), -1))
        R = self._rotation(x0)
        y = torch.cat((x0[:, :3], x0[:, 9:]), -1)
        out = {"loss_rot": self.ipdf.nll(c, R, generator=generator),
               # per dimension, so its scale does not grow with the joint count
               "loss_flow": -self.flow.log_prob(y, torch.cat((c, R.flatten(1)), -1)).mean() / y.shape[1],
               "loss_contact": contact_loss(self, x0, object_points, generator)}
        out["loss"] = out["loss_rot"] + out["loss_flow"] + out["loss_contact"]
        return out

    @torch.no_grad()
    def sample(self, object_points, n, text_emb=None, sampler=None, steps=None, guidance=None, generator=None,
               clip_x0: float = 1.2, eta=None) -> GraspPose:
        """Rotations from the IPDF, translation and joints from the flow (at temperature
        ``cfg.flow_temperature``), then contact-consistency adaptation; the diffusion sampling
        keywords are accepted for the common interface and ignored."""
        dev, obj_feat, text_feat, origin = self._conditions(object_points, 1, text_emb)
        c = self.cond_norm(torch.cat((obj_feat, text_feat), -1))
        R = self.ipdf.sample(c, n, generator=generator)
        y = self.flow.sample(torch.cat((c.expand(n, -1), R.flatten(1)), -1), self.cfg.flow_temperature, generator)
        x = torch.cat((y[:, :3], matrix_to_rot6d(R) * self.cfg.rot_scale, y[:, 3:]), -1)
        b = self.x0_bounds(clip_x0).to(dev)
        x, _ = adapt(self, torch.clamp(x, -b, b), _network_cloud(object_points, origin, dev), self.cfg.tta_steps,
                     self.cfg.tta_lr)
        return self.finish(torch.clamp(x, -b, b), origin)
