"""The scripted verifier: close along the pad normals, lift, hold — a fast pre-filter before PPO
and the baseline reported beside it.

Phases, in control steps of the DexTOG-v1 env: ``close`` steps moving the finger targets to the
squeeze targets (``sim.lift.squeeze_targets``); then the wrist rises ``lift_m`` over ``lift``
steps (skipped when the task holds the object fixed), then holds until the horizon. Actions are
the normalised delta targets the agent's controllers take. Task actuation (pressing a button,
turning a cap) is not scripted: for task-oriented tasks this verifies the grasp's hold only
and ``success`` is the task's own condition (so it is a lower bound on what a policy reaches).
"""

from __future__ import annotations

import torch

from dextog_dist.grasp.pose import GraspPose, matrix_to_rot6d
from dextog_dist.sim.agent import FINGER_DELTA_RAD, ROOT_DELTA_M
from dextog_dist.sim.floating import root_pose
from dextog_dist.sim.lift import squeeze_targets


def scripted_episode(env, grasp_index: int, seed: int = 0, squeeze_m: float = 0.01, close: int = 10,
                     lift: int = 40, lift_m: float = 0.12) -> dict:
    """Run one episode from grasp ``grasp_index``; returns success and the last reward terms."""
    u = env.unwrapped
    obs, info = env.reset(seed=seed, options={"grasp_index": grasp_index})
    start = u.goal[0].double()
    R, t = root_pose(start[:6].numpy()[None])
    hand = u.hand_model
    pose = GraspPose(trans=torch.as_tensor(t, dtype=torch.float32), rot6d=matrix_to_rot6d(torch.as_tensor(R, dtype=torch.float32)),
                     qpos=start[6:].float()[None], batch_size=[1])
    q_goal = squeeze_targets(hand, pose, squeeze_m)[0] if squeeze_m > 0 else pose.qpos[0]
    q_now = pose.qpos[0].clone()
    lift_per_step = lift_m / lift if not u.task.fixed_base else 0.0
    total, last = 0.0, info
    k = -1
    while True:  # until the time limit (truncation) or success (ManiSkill terminates on it)
        k += 1
        a = torch.zeros(env.action_space.shape)
        if k < close:
            step = (q_goal - q_now) / (close - k)
            q_now = q_now + step
            a[..., 6:] = (step / FINGER_DELTA_RAD).clamp(-1, 1)
        elif k < close + lift:
            a[..., 2] = lift_per_step / ROOT_DELTA_M
        obs, r, term, trunc, last = env.step(a)
        total += float(r.reshape(-1)[0])
        if bool(term.reshape(-1)[0]) or bool(trunc.reshape(-1)[0]):
            break
    return {"success": bool(last["success"].reshape(-1)[0]), "return": total,
            **{k: float(last[k].reshape(-1)[0]) for k in ("r_t", "r_l", "r_c", "p_d", "rise", "theta")}}


def scripted_verify(env, seeds: int = 1, progress: bool = False) -> dict:
    """Every grasp of the env's table, ``seeds`` episodes each -> per-grasp success share."""
    from tqdm import tqdm

    n = len(env.unwrapped.grasp_table)
    success = torch.zeros(n)
    returns = torch.zeros(n)
    for g in tqdm(range(n), desc="scripted verify", unit="grasp", disable=not progress):
        for s in range(seeds):
            r = scripted_episode(env, g, seed=s)
            success[g] += r["success"] / seeds
            returns[g] += r["return"] / seeds
    return {"success": success, "return": returns}
