"""The paper's task reward and success condition as a pure function of the task state.

r_t = alpha1 (theta - theta0)            task progress of the object's joint (normalised)
r_l = alpha2 min(h - h0, h_max)          lift of the object base
r_c = alpha3 [h - h0 > h_hat and theta > theta_hat]   completion bonus
p_d = -alpha4 dist(palm, object)         drop penalty: palm centre to the object's centre
Per task (``tasks.Task``): lift-and-hold has no joint, so r_t = 0 and success is the height
alone; cap twisting holds the bottle fixed, so r_l = 0 and success is theta alone (the choice
the issue asks to state). Heights are measured from the episode's start (h0), as the paper's
"lift 10 cm" reads.
"""

from __future__ import annotations

import torch

from dextog_dist.tasks import Task


def task_reward(task: Task, theta: torch.Tensor, theta0: torch.Tensor, h: torch.Tensor, h0: torch.Tensor,
                palm_dist: torch.Tensor) -> dict[str, torch.Tensor]:
    """All B-batched; returns the terms r_t, r_l, r_c, p_d, their sum ``reward`` and ``success``."""
    a = task.reward
    lifted = (h - h0) > task.success_height if task.success_height is not None else torch.ones_like(h, dtype=torch.bool)
    turned = theta > task.success_theta if task.success_theta is not None else torch.ones_like(h, dtype=torch.bool)
    success = lifted & turned
    zero = torch.zeros_like(h)
    r_t = a.alpha_task * (theta - theta0) if task.success_theta is not None else zero
    r_l = a.alpha_lift * torch.clamp(h - h0, max=a.h_max) if task.success_height is not None else zero
    r_c = a.alpha_complete * success.to(h.dtype)
    p_d = -a.alpha_drop * palm_dist
    return {"r_t": r_t, "r_l": r_l, "r_c": r_c, "p_d": p_d, "reward": r_t + r_l + r_c + p_d, "success": success}
