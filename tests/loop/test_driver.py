"""The driver's placement check: which roles no alive node can hold (pure, no Ray)."""

import pytest

from dextog_dist.config import ConfigError, LoopConfig, RoleConfig
from dextog_dist.loop.driver import _role_asks, unplaceable


def test_a_role_asking_for_a_resource_no_node_declares_is_named():
    L = LoopConfig(verifier="scripted", samplers=RoleConfig(num_cpus=0.5, resources={"sampler": 1}))
    asks = _role_asks(L)
    head = {"CPU": 2.0, "memory": 1e9, "node:127.0.0.1": 1.0}
    assert unplaceable(asks, [head]) == ["samplers"]
    assert unplaceable(asks, [head, {"CPU": 2.0, "sampler": 1.0}]) == []


def test_one_node_must_hold_the_whole_actor():
    # 1.5 CPUs in all, but no node with one full CPU: the learner cannot start anywhere.
    L = LoopConfig(verifier="scripted", learner=RoleConfig(num_cpus=1.0))
    assert unplaceable(_role_asks(L), [{"CPU": 0.75}, {"CPU": 0.75}]) == ["learner"]


def test_the_policy_learner_counts_only_when_ppo_labels():
    gpu = RoleConfig(num_cpus=0.5, num_gpus=1.0)
    assert "policy_learner" in unplaceable(_role_asks(LoopConfig(verifier="ppo", policy_learner=gpu)), [{"CPU": 8.0}])
    assert unplaceable(_role_asks(LoopConfig(verifier="scripted", policy_learner=gpu)), [{"CPU": 8.0}]) == []


def test_a_negative_wait_is_refused():
    with pytest.raises(ConfigError, match="placement_wait_s"):
        LoopConfig(placement_wait_s=-1)
