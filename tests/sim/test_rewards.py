"""The paper's reward terms on constructed task states."""

from __future__ import annotations

import torch

from dextog_dist.sim.rewards import task_reward
from dextog_dist.tasks import get_task


def _r(task, theta, h, dist, theta0=0.0, h0=0.0):
    t = lambda v: torch.tensor([float(v)])  # noqa: E731
    return {k: float(v[0]) for k, v in task_reward(get_task(task), t(theta), t(theta0), t(h), t(h0), t(dist)).items()}


def test_lifted_12cm_with_theta_07_gets_the_completion_bonus():
    r = _r("spray_press", theta=0.7, h=0.12, dist=0.05)
    assert r["success"] and r["r_c"] == 50.0
    assert abs(r["r_t"] - 80 * 0.7) < 1e-5 and abs(r["r_l"] - 10 * 0.12) < 1e-6 and abs(r["p_d"] + 0.5) < 1e-6
    assert abs(r["reward"] - (56 + 1.2 + 50 - 0.5)) < 1e-4


def test_no_bonus_below_either_threshold_and_lift_is_capped():
    assert not _r("spray_press", theta=0.5, h=0.12, dist=0.0)["success"]
    assert not _r("spray_press", theta=0.7, h=0.09, dist=0.0)["success"]
    assert abs(_r("stapler_click", theta=0.0, h=0.40, dist=0.0)["r_l"] - 10 * 0.15) < 1e-6  # h_max 15 cm


def test_object_pushed_away_gives_the_drop_penalty():
    near, far = _r("pen_press", 0.0, 0.0, dist=0.03), _r("pen_press", 0.0, 0.0, dist=0.30)
    assert abs(far["p_d"] + 3.0) < 1e-6 and far["reward"] < near["reward"]


def test_cap_twist_ignores_height_and_lift_and_hold_ignores_theta():
    cap = _r("cap_twist", theta=0.65, h=0.0, dist=0.0)
    assert cap["success"] and cap["r_l"] == 0.0
    hold = _r("lift_and_hold", theta=0.9, h=0.11, dist=0.0)
    assert hold["success"] and hold["r_t"] == 0.0
    assert not _r("lift_and_hold", theta=0.9, h=0.05, dist=0.0)["success"]
