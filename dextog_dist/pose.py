"""The grasp pose: wrist rotation (6D), wrist translation and finger joints, as named tensors.

This is the only module that knows how a pose is laid out as a flat vector for a network
(``pack``/``unpack``); everything else passes ``GraspPose`` and reads fields by name.

Rotation uses the continuous 6D representation (Zhou et al. 2019) as DexTOG writes it: two
3-vectors p1, p2 are orthonormalised by Gram-Schmidt,
    r1 = p1 / |p1|,   r2 = (p2 - (r1 . p2) r1) / |p2 - (r1 . p2) r1|,   r3 = r1 x r2,
and R = [r1 r2 r3] has them as columns. (The paper prints ``p2 - p1 . p2``; the projection must
be onto the unit r1 for r2 to be orthogonal, which is what we do.) Adding noise to (p1, p2) is
then a small change of rotation, which is why the diffusion model works in this space.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import tensorclass

_NORM_EPS = 1e-8


@tensorclass
class GraspPose:
    """trans: N,3 (metres, root link origin in the object frame); rot6d: N,6 (columns 1 and 2 of
    the wrist rotation); qpos: N,J (grasp joints in the hand's order, radians)."""

    trans: torch.Tensor
    rot6d: torch.Tensor
    qpos: torch.Tensor

    @classmethod
    def from_matrix(cls, rot: torch.Tensor, trans: torch.Tensor, qpos: torch.Tensor) -> GraspPose:
        return cls(trans=trans, rot6d=matrix_to_rot6d(rot), qpos=qpos, batch_size=trans.shape[:-1])

    def rotation(self) -> torch.Tensor:
        """N,3,3 orthonormal wrist rotation (valid for any 6D input that is not degenerate)."""
        return rot6d_to_matrix(self.rot6d)

    def root_transform(self) -> torch.Tensor:
        """N,4,4 root link pose in the object frame."""
        T = torch.zeros(*self.trans.shape[:-1], 4, 4, dtype=self.trans.dtype, device=self.trans.device)
        T[..., :3, :3] = self.rotation()
        T[..., :3, 3] = self.trans
        T[..., 3, 3] = 1.0
        return T

    @property
    def num_joints(self) -> int:
        return self.qpos.shape[-1]


def rot6d_to_matrix(x: torch.Tensor) -> torch.Tensor:
    """...,6 -> ...,3,3 by Gram-Schmidt (the module docstring has the equations)."""
    p1, p2 = x[..., :3], x[..., 3:6]
    r1 = p1 / p1.norm(dim=-1, keepdim=True).clamp(min=_NORM_EPS)
    u = p2 - (r1 * p2).sum(-1, keepdim=True) * r1
    # p2 (nearly) parallel to p1 leaves no second direction (a raw network output can do this):
    # take any direction orthogonal to r1 instead of a degenerate, non-rotation matrix.
    axis = torch.nn.functional.one_hot(r1.abs().argmin(-1), 3).to(r1.dtype)
    fallback = torch.cross(r1, axis, dim=-1)
    u = torch.where(u.norm(dim=-1, keepdim=True) < 1e-6, fallback, u)
    r2 = u / u.norm(dim=-1, keepdim=True).clamp(min=_NORM_EPS)
    r3 = torch.cross(r1, r2, dim=-1)
    return torch.stack((r1, r2, r3), dim=-1)


def matrix_to_rot6d(R: torch.Tensor) -> torch.Tensor:
    """...,3,3 -> ...,6: the first two columns."""
    return torch.cat((R[..., :, 0], R[..., :, 1]), dim=-1)


@dataclass(frozen=True)
class PoseNormalizer:
    """Maps poses to and from the unit range the diffusion model works in.

    Joints go linearly from [lower, upper] to [-1, 1]; translation is divided by ``trans_scale``
    (metres: the object's scale, e.g. its bounding radius plus the hand's reach, so that
    translations of a grasp fall in about [-1, 1]); the 6D rotation (entries in [-1, 1]) is
    multiplied by ``rot_scale`` (1 = passes through).
    """

    joint_lower: torch.Tensor  # J
    joint_upper: torch.Tensor  # J
    trans_scale: float
    rot_scale: float = 1.0

    def __post_init__(self):
        if not self.trans_scale > 0:
            raise ValueError(f"trans_scale must be positive, got {self.trans_scale}")
        if not self.rot_scale > 0:
            raise ValueError(f"rot_scale must be positive, got {self.rot_scale}")
        if bool((self.joint_upper <= self.joint_lower).any()):
            raise ValueError("every joint needs upper > lower to be normalised")

    def normalize(self, pose: GraspPose) -> GraspPose:
        lo, hi = self.joint_lower.to(pose.qpos), self.joint_upper.to(pose.qpos)
        return GraspPose(trans=pose.trans / self.trans_scale, rot6d=pose.rot6d * self.rot_scale,
                         qpos=2 * (pose.qpos - lo) / (hi - lo) - 1, batch_size=pose.batch_size)

    def denormalize(self, pose: GraspPose) -> GraspPose:
        lo, hi = self.joint_lower.to(pose.qpos), self.joint_upper.to(pose.qpos)
        return GraspPose(trans=pose.trans * self.trans_scale, rot6d=pose.rot6d / self.rot_scale,
                         qpos=lo + (pose.qpos + 1) * 0.5 * (hi - lo), batch_size=pose.batch_size)


def pose_dim(num_joints: int) -> int:
    return 3 + 6 + num_joints


def pack(pose: GraspPose) -> torch.Tensor:
    """GraspPose -> N, 9+J vector laid out [trans | rot6d | qpos] (for networks only)."""
    return torch.cat((pose.trans, pose.rot6d, pose.qpos), dim=-1)


def unpack(x: torch.Tensor) -> GraspPose:
    """Inverse of ``pack``."""
    return GraspPose(trans=x[..., :3], rot6d=x[..., 3:9], qpos=x[..., 9:], batch_size=x.shape[:-1])
