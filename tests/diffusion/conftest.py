"""Fixtures of the DexDiffu tests: a tiny network and a two-grasp training set."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from dextog_dist.diffusion.data import TrainingSet
from dextog_dist.pose import GraspPose, rot6d_to_matrix

TINY = dict(object_points=128, hand_points=32, hidden=256, units=2, point_feature=64, text_feature=64,
            time_feature=32, batch=8, rotate_z=False, uncond_prob=0.0, ema_decay=0.0)


def _two_grasps(shadow, bottle):
    """Two distinct grasps of one bottle (palm-side wrap and the same hand turned and flexed),
    each with its own random unit text embedding."""
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    a = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    Rz = torch.tensor([[[-1.0, 0, 0], [0, -1, 0], [0, 0, 1]]])  # the same grasp from the other side
    b = GraspPose.from_matrix(Rz @ a.rotation(), (Rz @ a.trans[..., None])[..., 0], (a.qpos * 0.5))
    pose = torch.cat([a, b])
    g = TensorDict({"trans": pose.trans, "rot": rot6d_to_matrix(pose.rot6d), "qpos": pose.qpos,
                    "obj": torch.zeros(2, dtype=torch.long), "text": torch.arange(2)}, batch_size=[2])
    g = torch.cat([g] * 4)  # a batch of 8
    clouds = torch.stack([bottle.surface_points(0.0, 128, seed=k)[0][0] for k in range(2)])[None]
    emb = torch.nn.functional.normalize(torch.randn(2, 16, generator=torch.Generator().manual_seed(0)), dim=-1)
    return pose, TrainingSet(g, clouds, emb, ["bottle_000"], ["a", "b"], ["x", "x"])


@pytest.fixture(scope="session")
def tiny() -> dict:
    """DiffusionConfig fields of a network small enough to overfit in seconds."""
    return dict(TINY)


@pytest.fixture(scope="session")
def two_grasps():
    """``two_grasps(shadow, bottle)`` -> (the two poses, their TrainingSet)."""
    return _two_grasps
