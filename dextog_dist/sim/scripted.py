"""The scripted verifier: close along the pad normals, lift, act out the task, hold — a fast
pre-filter before PPO and the baseline reported beside it.

Phases, in control steps of the DexTOG-v1 env (actions are the normalised delta targets of the
agent's controllers):
1. ``close`` steps moving the finger targets to the squeeze targets (every pad ``squeeze_m``
   along its normal, ``sim.lift.squeeze_targets``);
2. the wrist rises ``lift_m`` over ``lift`` steps (skipped when the task holds the object's
   base fixed);
3. the task's action over ``act`` steps: the actuating fingers (``grasp.rules.actuating_fingers``:
   the finger on the button or trigger, thumb and index/middle on a stapler) press their pads
   a further ``press_m`` along their normals; for cap twisting the wrist turns ``twist_rad``
   about the object's vertical axis through the cap centre, fingers holding;
4. hold until the horizon (or success: ManiSkill ends the episode on it).

The squeeze sets the grip force (the finger drives' stiffness times the joint offset it asks
for). On 57 analytic grasps of five objects (35 pass the raw lift test), the lift-and-hold
passed 61% with a 1 cm squeeze, 65% with 1.5 cm and 74% with 2 cm (100 Hz physics, 50 solver
iterations): 2 cm is the default; the open hand still fails.
"""

from __future__ import annotations

import numpy as np
import torch

from dextog_dist.grasp.pose import GraspPose, matrix_to_rot6d
from dextog_dist.sim.agent import FINGER_DELTA_RAD, ROOT_DELTA_M, ROOT_DELTA_RAD
from dextog_dist.sim.floating import root_pose, root_qpos
from dextog_dist.sim.lift import squeeze_targets


def _twist_path(start6: np.ndarray, centre: np.ndarray, angle: float, steps: int) -> np.ndarray:
    """steps+1,6 root joint values turning the root pose ``angle`` about world z through
    ``centre`` (the object's base frame is the world frame: it stands at the origin)."""
    R0, t0 = root_pose(start6[None])
    out = []
    for k in range(steps + 1):
        a = angle * k / steps
        c, s = np.cos(a), np.sin(a)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        out.append(root_qpos(Rz @ R0[0], centre + Rz @ (t0[0] - centre))[0])
    return np.array(out)


def scripted_episode(env, grasp_index: int, seed: int = 0, squeeze_m: float = 0.02, close: int = 10,
                     lift: int = 40, lift_m: float = 0.12, act: int = 20, press_m: float = 0.02,
                     twist_rad: float = 2.2) -> dict:
    """Run one episode from grasp ``grasp_index``; returns success and the last reward terms."""
    from dextog_dist.grasp.rules import actuating_fingers

    u = env.unwrapped
    obs, info = env.reset(seed=seed, options={"grasp_index": grasp_index})
    start = u.goal[0].double()
    R, t = root_pose(start[:6].numpy()[None])
    hand, task = u.hand_model, u.task
    pose = GraspPose(trans=torch.as_tensor(t, dtype=torch.float32), rot6d=matrix_to_rot6d(torch.as_tensor(R, dtype=torch.float32)),
                     qpos=start[6:].float()[None], batch_size=[1])
    q_goal = squeeze_targets(hand, pose, squeeze_m)[0] if squeeze_m > 0 else pose.qpos[0]
    q_now = pose.qpos[0].clone()
    n_lift = 0 if task.fixed_base else lift
    q_press, twist = None, None
    if task.task_oriented and task.id == "cap_twist":
        centre = u.object_model.label_point("cap_centre", 0.0)[0].double().numpy()
        twist = _twist_path(start[:6].numpy(), centre, twist_rad, act)
    elif task.task_oriented:
        fingers = actuating_fingers(task.id, hand, u.object_model, pose)[0]
        q_press = squeeze_targets(hand, pose, torch.where(fingers, squeeze_m + press_m, squeeze_m))[0]
    total, last = 0.0, info
    k = -1
    while True:  # until the time limit (truncation) or success (ManiSkill terminates on it)
        k += 1
        a = torch.zeros(env.action_space.shape)
        if k < close:
            step = (q_goal - q_now) / (close - k)
            q_now = q_now + step
            a[..., 6:] = (step / FINGER_DELTA_RAD).clamp(-1, 1)
        elif k < close + n_lift:
            a[..., 2] = lift_m / lift / ROOT_DELTA_M
        elif k < close + n_lift + act:
            j = k - close - n_lift
            if q_press is not None:
                step = (q_press - q_now) / (act - j)
                q_now = q_now + step
                a[..., 6:] = (step / FINGER_DELTA_RAD).clamp(-1, 1)
            elif twist is not None:
                d = twist[j + 1] - twist[j]
                d[3:] = (d[3:] + np.pi) % (2 * np.pi) - np.pi  # Euler angles wrap
                scale = np.array([ROOT_DELTA_M] * 3 + [ROOT_DELTA_RAD] * 3)
                a[..., :6] = torch.as_tensor(d / scale, dtype=torch.float32).clamp(-1, 1)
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
