"""The 6D rotation, normalisation and packing of grasp poses."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.pose import GraspPose, PoseNormalizer, matrix_to_rot6d, pack, pose_dim, rot6d_to_matrix, unpack


def _random_rotations(n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    q, r = torch.linalg.qr(torch.randn(n, 3, 3, generator=g, dtype=torch.float64))
    q = q * torch.sign(torch.diagonal(r, dim1=-2, dim2=-1))[:, None, :]
    return q * torch.det(q)[:, None, None]  # det +1


def test_matrix_rot6d_round_trip():
    R = _random_rotations(256)
    torch.testing.assert_close(rot6d_to_matrix(matrix_to_rot6d(R)), R)
    x = torch.randn(64, 6, dtype=torch.float64)
    torch.testing.assert_close(matrix_to_rot6d(rot6d_to_matrix(matrix_to_rot6d(rot6d_to_matrix(x)))),
                               matrix_to_rot6d(rot6d_to_matrix(x)))


def test_non_orthogonal_6d_maps_to_a_valid_rotation():
    x = torch.randn(512, 6, dtype=torch.float64) * torch.tensor([3.0, 0.1, 2, 5, 1, 0.2], dtype=torch.float64)
    R = rot6d_to_matrix(x)
    eye = torch.eye(3, dtype=torch.float64).expand(512, 3, 3)
    torch.testing.assert_close(R.transpose(1, 2) @ R, eye)
    torch.testing.assert_close(torch.det(R), torch.ones(512, dtype=torch.float64))
    # Gram-Schmidt: the first column is p1's direction and the second lies in the p1-p2 plane.
    torch.testing.assert_close(R[..., 0], torch.nn.functional.normalize(x[:, :3], dim=-1))
    normal = torch.cross(x[:, :3], x[:, 3:], dim=-1)
    assert (R[..., 1] * normal).sum(-1).abs().max() < 1e-9 * normal.norm(dim=-1).max()


def test_rot6d_is_differentiable():
    x = torch.randn(4, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(rot6d_to_matrix, (x,))


def _pose(n=8, J=22, seed=0) -> GraspPose:
    g = torch.Generator().manual_seed(seed)
    return GraspPose(trans=torch.randn(n, 3, generator=g) * 0.1, rot6d=torch.randn(n, 6, generator=g),
                     qpos=torch.rand(n, J, generator=g), batch_size=[n])


def test_normalizer_round_trip_and_limits():
    lo, hi = torch.full((22,), -0.5), torch.full((22,), 1.5)
    norm = PoseNormalizer(lo, hi, trans_scale=0.25)
    pose = _pose()
    back = norm.denormalize(norm.normalize(pose))
    torch.testing.assert_close(back.qpos, pose.qpos)
    torch.testing.assert_close(back.trans, pose.trans)
    edges = GraspPose(trans=torch.full((2, 3), 0.25), rot6d=torch.zeros(2, 6), qpos=torch.stack([lo, hi]), batch_size=[2])
    n = norm.normalize(edges)
    torch.testing.assert_close(n.qpos, torch.stack([-torch.ones(22), torch.ones(22)]))
    torch.testing.assert_close(n.trans, torch.ones(2, 3))
    scaled = PoseNormalizer(lo, hi, trans_scale=0.25, rot_scale=2.0)
    torch.testing.assert_close(scaled.normalize(pose).rot6d, 2 * pose.rot6d)
    torch.testing.assert_close(scaled.denormalize(scaled.normalize(pose)).rot6d, pose.rot6d)


def test_normalizer_rejects_bad_values():
    with pytest.raises(ValueError, match="trans_scale"):
        PoseNormalizer(torch.zeros(2), torch.ones(2), trans_scale=0.0)
    with pytest.raises(ValueError, match="rot_scale"):
        PoseNormalizer(torch.zeros(2), torch.ones(2), trans_scale=1.0, rot_scale=-1.0)
    with pytest.raises(ValueError, match="upper > lower"):
        PoseNormalizer(torch.zeros(2), torch.tensor([1.0, 0.0]), trans_scale=1.0)


def test_pack_unpack():
    pose = _pose()
    x = pack(pose)
    assert x.shape == (8, pose_dim(22))
    back = unpack(x)
    for k in ("trans", "rot6d", "qpos"):
        torch.testing.assert_close(getattr(back, k), getattr(pose, k))


def test_root_transform():
    R = _random_rotations(3).float()
    pose = GraspPose.from_matrix(R, torch.randn(3, 3), torch.zeros(3, 22))
    T = pose.root_transform()
    torch.testing.assert_close(T[:, :3, :3], R)
    torch.testing.assert_close(T[:, :3, 3], pose.trans)
    torch.testing.assert_close(T[:, 3], torch.tensor([0.0, 0, 0, 1]).expand(3, 4))
