"""The TorchRL wrapper over DexTOG-v1: specs, rollouts, seeding."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("mani_skill")


@pytest.fixture(scope="module")
def env(objects):
    from dextog_dist.grasp.pose import GraspPose
    from dextog_dist.rl.env import DexTogEnv
    from tests.sim.test_lift import _WRAP_Q, _WRAP_R, _WRAP_T

    g = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    e = DexTogEnv("lift_and_hold", objects("bottle", 0).folder, torch.cat([g, g]))
    yield e
    e.close()


def test_check_env_specs(env):
    from torchrl.envs.utils import check_env_specs

    check_env_specs(env)


def test_rollout_shapes_and_seeded_determinism(env):
    env.set_seed(3)
    a = env.rollout(5)
    env.set_seed(3)
    b = env.rollout(5, policy=lambda td: td.set("action", torch.zeros(1, 28)))
    assert a.batch_size == torch.Size([1, 5]) and a["next", "reward"].shape == (1, 5, 1)
    assert a["next", "success"].dtype == torch.bool
    env.set_seed(3)
    c = env.rollout(5, policy=lambda td: td.set("action", torch.zeros(1, 28)))
    assert torch.equal(b["next", "observation"], c["next", "observation"])
