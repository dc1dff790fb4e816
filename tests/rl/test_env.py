"""The TorchRL wrapper over DexTOG-v1: specs, rollouts, seeding."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("mani_skill")


@pytest.fixture(scope="module")
def env(objects):
    from dextog_dist.pose import GraspPose
    from dextog_dist.rl.env import RLTaskEnv
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    g = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    e = RLTaskEnv("lift_and_hold", objects("bottle", 0).folder, torch.cat([g, g]))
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


def test_the_scripted_base_replays_the_scripted_verifier(objects):
    """base="scripted": a zero residual is the scripted verifier (the wrap lifts the bottle, an
    open hand beside it does not), the observation carries the phase, and specs still hold."""
    from torchrl.envs.utils import check_env_specs

    from dextog_dist.pose import GraspPose
    from dextog_dist.rl.env import RLTaskEnv
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    wrap = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    beside = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([[_WRAP_T[0] + 0.03, *_WRAP_T[1:]]]),
                                   torch.zeros(1, 22))
    e = RLTaskEnv("lift_and_hold", objects("bottle", 0).folder, torch.cat([wrap, beside]), base="scripted")
    plain = RLTaskEnv("lift_and_hold", objects("bottle", 0).folder, wrap)
    try:
        check_env_specs(e)
        assert e.observation_spec["observation"].shape[-1] == plain.observation_spec["observation"].shape[-1] + 1
        zero = lambda td: td.set("action", torch.zeros(1, 28))  # noqa: E731
        out = {}
        for g in (0, 1):
            e.next_grasp_index = g
            td = e.rollout(100, policy=zero, break_when_any_done=True)
            out[g] = td
        phase = out[0]["observation"][0, :, -1]
        assert torch.allclose(phase, torch.arange(len(phase)) / 100.0)
        assert bool(out[0]["next", "success"].any()) and not bool(out[1]["next", "success"].any())
        with pytest.raises(ValueError, match="unknown action base"):
            RLTaskEnv("lift_and_hold", objects("bottle", 0).folder, wrap, base="arm")
    finally:
        e.close()
        plain.close()


def _constant(a: torch.Tensor):
    return lambda td: td.set("action", a.clone())


def test_an_offset_residual_shifts_the_targets_once_a_delta_residual_integrates(objects):
    """A constant action c on the scripted base: "offset" holds the wrist target c x scale x 1 cm
    off the scripted path however long it acts; "delta" adds c x 1 cm every step (the drift that
    made PPO fall below its base). A zero action is the scripted path under both."""
    from dextog_dist.pose import GraspPose
    from dextog_dist.rl.env import RLTaskEnv
    from dextog_dist.sim.agent import ROOT_DELTA_M
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    wrap = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    folder = objects("bottle", 0).folder
    c, steps = 0.2, 15
    x_target = {}
    for residual, scale, action in (("offset", 1.0, 0.0), ("offset", 1.0, c), ("offset", 0.5, c), ("delta", 1.0, c)):
        e = RLTaskEnv("lift_and_hold", folder, wrap, base="scripted", residual=residual, residual_scale=scale)
        try:
            e.set_seed(0)
            a = torch.zeros(1, 28)
            a[:, 0] = action  # wrist x: the scripted path never moves it
            e.rollout(steps, policy=_constant(a))
            x_target[(residual, scale, action)] = float(e.unwrapped.agent.controller.controllers["root"]._target_qpos[0, 0])
        finally:
            e.close()
    x0 = x_target[("offset", 1.0, 0.0)]
    assert x_target[("offset", 1.0, c)] - x0 == pytest.approx(c * ROOT_DELTA_M, abs=1e-6)
    assert x_target[("offset", 0.5, c)] - x0 == pytest.approx(0.5 * c * ROOT_DELTA_M, abs=1e-6)
    assert x_target[("delta", 1.0, c)] - x0 == pytest.approx(steps * c * ROOT_DELTA_M, abs=1e-6)
    with pytest.raises(ValueError, match="unknown residual"):
        RLTaskEnv("lift_and_hold", folder, wrap, base="scripted", residual="sum")
