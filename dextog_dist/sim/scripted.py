"""The scripted verifier: close along the pad normals, lift, act out the task, hold — a fast
pre-filter before PPO and the baseline reported beside it.

Phases, in control steps of the DexTOG-v1 env (actions are the normalised delta targets of the
agent's controllers):
1. ``close`` steps moving the finger targets to the squeeze targets (every pad ``squeeze_m``
   along its normal, ``sim.lift.squeeze_targets``; the pads that only hold while others act go
   the task's ``grip_squeeze``, the actuating ones its ``act_squeeze``);
2. the wrist rises ``lift_m`` over ``lift`` steps (skipped when the task holds the object's
   base fixed);
3. the task's action over ``act`` steps: the actuating fingers (``grasp.rules.actuating_fingers``:
   the finger on the button or trigger, thumb and index/middle on a stapler) press a further
   ``press_m`` (the task's ``press`` where it names one): a button or trigger the way it moves
   under the fingertip (``press_along``), a stapler's pads along their normals; for cap twisting the wrist turns ``twist_rad``
   about the object's vertical axis through the cap centre, fingers holding, over as many steps
   as the root's rotation limit needs (``twist_actions``: 86 for 3 rad);
4. hold until the horizon (or success: ManiSkill ends the episode on it).

The squeeze sets the grip force (the finger drives' stiffness times the joint offset it asks
for). 3 cm is the default: it succeeds more often than 2 cm, while 4 cm loses triggers and caps.
A pump's head pushed by its finger while the sprayer rests on the ground is pushed back by the
ground; once lifted, the same push must be carried by the other pads' friction, and with a 2 cm
squeeze the body slid down the grip until the push was gone. Pressing along the travel rather
than the pad normal helps sprays and triggers. Measurements:
docs/experiments/code-script-params.md#e-script-squeeze and #e-press-along.
"""

from __future__ import annotations

import numpy as np
import torch

from dextog_dist.config import ScriptConfig
from dextog_dist.pose import GraspPose, matrix_to_rot6d
from dextog_dist.sim.agent import FINGER_DELTA_RAD, ROOT_DELTA_M, ROOT_DELTA_RAD
from dextog_dist.sim.envs import HORIZON, SEED_JITTER_M, SEED_JITTER_RAD
from dextog_dist.sim.floating import root_pose, root_qpos
from dextog_dist.sim.lift import squeeze_targets


def _twist_path(start6: np.ndarray, centre: np.ndarray, angle: float, steps: int) -> np.ndarray:
    """steps+1,6 root joint values turning the root pose ``angle`` about world z through
    ``centre`` (the object's base frame is the world frame: it stands at the origin). Each
    step's Euler triple is the one nearest the previous step's among (a, b, c) and
    (a + pi, pi - b, c + pi), shifted by whole turns: scipy returns b in [-pi/2, pi/2], so a
    path through the pitch limit would otherwise jump by pi in a and c. (At gimbal lock itself
    a and c still swing fast: a singularity of the root's three revolute joints.)"""
    R0, t0 = root_pose(start6[None])
    out = []
    for k in range(steps + 1):
        a = angle * k / steps
        c, s = np.cos(a), np.sin(a)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        q = root_qpos(Rz @ R0[0], centre + Rz @ (t0[0] - centre))[0]
        if out:
            prev = out[-1][3:]
            best = None
            for abc in (q[3:], q[3:] * np.array([1.0, -1.0, 1.0]) + np.array([np.pi, np.pi, np.pi])):
                abc = abc + 2 * np.pi * np.round((prev - abc) / (2 * np.pi))
                if best is None or np.abs(abc - prev).sum() < np.abs(best - prev).sum():
                    best = abc
            q = np.concatenate([q[:3], best])
        out.append(q)
    return np.array(out)


# The twist turns the wrist at this share of the root's per-step rotation limit: the Euler-angle
# steps of a turn about z through the cap are not all the turn's own size.
TWIST_RATE = 0.7


def twist_actions(start6: np.ndarray, centre: np.ndarray, angle: float, min_steps: int,
                  max_steps: int = 90) -> np.ndarray:
    """n,6 normalised root actions turning the wrist ``angle`` about world z through ``centre``,
    in as many steps as the root's delta limits need (at least ``min_steps``, at most
    ``max_steps``: the plan gives what the horizon leaves after the closing): every entry is
    within [-1, 1], so the controller's clamp leaves the path as planned (except right
    at gimbal lock, where the clipped steps are what the controller would do). (Squeezed into the
    press phase's 20 steps, a 2.2 rad turn asks 0.11 rad a step of a 0.05 rad limit, and the
    clamped wrist turns ~1 rad, short of the 1.9 rad a cap needs for theta 0.6;
    docs/experiments/code-script-params.md#e-twist.)"""
    steps = min(max_steps, max(min_steps, int(np.ceil(abs(angle) / (TWIST_RATE * ROOT_DELTA_RAD)))))
    scale = np.array([ROOT_DELTA_M] * 3 + [ROOT_DELTA_RAD] * 3)
    for _ in range(3):  # Euler steps near gimbal lock can exceed the turn's own: lengthen, at most 3 times
        a = np.diff(_twist_path(start6, centre, angle, steps), axis=0) / scale
        worst = np.abs(a).max()
        if worst <= 1.0 or steps >= max_steps:
            break
        steps = min(max_steps, int(np.ceil(steps * worst * 1.05)))
    return np.clip(a, -1.0, 1.0)  # at gimbal lock itself the controller would clamp it anyway


# The verifier's phases are a config section (``ppo.script``, config.ScriptConfig); the old name stays.
ScriptParams = ScriptConfig


class ScriptedPlan:
    """The scripted actions of every env of a DexTOG-v1 env, planned from each env's starting
    grasp at reset (``plan``) and read per control step (``action``): the scripted verifier's
    controller, and the base a residual PPO policy corrects (``rl.env.RLTaskEnv(base=...)``).
    Each phase moves the drive targets along a straight line at a constant rate, so the action
    depends only on the env's step count, not on the state."""

    def __init__(self, env, params: ScriptParams | None = None):
        u = env.unwrapped
        self.u, self.p = u, params or ScriptParams()
        self.n_lift = 0 if u.task.fixed_base else self.p.lift
        n, J = u.num_envs, u.hand_model.num_joints
        self.close_step = torch.zeros(n, J)
        self.press_step = torch.zeros(n, J)
        self.twist_step = torch.zeros(n, max(self.p.act, 1), 6)
        self.n_act = torch.full((n,), self.p.act, dtype=torch.long)  # the task phase's length per env
        # Plans by grasp index: a plan depends only on the starting grasp, and planning one
        # (squeeze targets by damped least squares on the fingertip Jacobian) costs ~0.2 s, a
        # tenth of a PPO episode's collection when every reset replans.
        self._cache: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}

    def plan(self, env_idx: torch.Tensor | None = None) -> None:
        """Plan the envs ``env_idx`` (all by default) from their current starting grasps."""
        u = self.u
        idx = torch.arange(u.num_envs) if env_idx is None else torch.as_tensor(env_idx).reshape(-1).cpu()
        grasps = u.grasp_index[idx].cpu().tolist()
        # The finger plans are a grasp's (its start in the object's frame); a twist turns the
        # wrist in the world, so it is planned again for each placement.
        new = [(row, g) for row, g in zip(idx.tolist(), grasps) if g not in self._cache]
        if new:
            rows = torch.tensor([row for row, _ in new])
            self._plan(rows)
            for row, g in new:
                self._cache[g] = (self.close_step[row].clone(), self.press_step[row].clone())
        for row, g in zip(idx.tolist(), grasps):
            self.close_step[row], self.press_step[row] = self._cache[g]
        if self.u.task.id == "cap_twist" and self.u.task.task_oriented and self.p.act > 0:
            self._plan_twist(idx)

    def _set_twist(self, row: int, a: torch.Tensor) -> None:
        if len(a) > self.twist_step.shape[1]:
            grown = torch.zeros(self.twist_step.shape[0], len(a), 6)
            grown[:, : self.twist_step.shape[1]] = self.twist_step
            self.twist_step = grown
        self.twist_step[row] = 0.0
        self.twist_step[row, : len(a)] = a
        self.n_act[row] = len(a)

    def _plan(self, idx: torch.Tensor) -> None:
        """Compute the plans of the envs ``idx`` from their starting grasps (``plan`` keeps them)."""
        from dextog_dist.grasp.rules import actuating_fingers

        u, p = self.u, self.p
        start = u.start_local[idx].detach().cpu().double()
        R, t = root_pose(start[:, :6].numpy())
        hand, task = u.hand_model, u.task
        pose = GraspPose(trans=torch.as_tensor(t, dtype=torch.float32),
                         rot6d=matrix_to_rot6d(torch.as_tensor(R, dtype=torch.float32)),
                         qpos=start[:, 6:].float(), batch_size=[len(idx)])
        fingers = (actuating_fingers(task.id, hand, u.object_model, pose)
                   if task.task_oriented and task.id != "cap_twist" else None)
        grip, act, press = p.grip_squeeze_m(task.id), p.act_squeeze_m(task.id), p.press_for(task.id)
        # Per pad: the actuating ones the task's act squeeze, the holding ones its grip squeeze
        # (every pad holds in cap twisting, which turns the wrist).
        squeeze = grip if fingers is None or grip == act else torch.where(fingers, act, grip)
        q_goal = squeeze_targets(hand, pose, squeeze) if max(act, grip) > 0 else pose.qpos
        self.close_step[idx] = (q_goal - pose.qpos) / p.close / FINGER_DELTA_RAD
        if not task.task_oriented or p.act <= 0:
            return
        if task.id == "cap_twist":
            return  # the wrist's turn: _plan_twist
        if p.press_along == "travel" and task.id != "stapler_click":
            # The way the button or trigger moves at the fingertip: a pad normal tilted off
            # the head's axis pushes it sideways and tips the sprayer in the grip.
            tips, _ = hand.fingertips(hand.link_poses(pose))
            way = u.object_model.joint_motion(tips.detach())
            offset = torch.where(fingers[..., None], press * way, torch.zeros_like(way))
            q_press = squeeze_targets(hand, pose, squeeze, offset=offset)
        else:  # a stapler: thumb and index / middle close on each other along their pads
            q_press = squeeze_targets(hand, pose, torch.where(fingers, act + press, grip))
        self.press_step[idx] = (q_press - q_goal) / p.act / FINGER_DELTA_RAD

    def _plan_twist(self, idx: torch.Tensor) -> None:
        """The wrist's turn about world z through the placed cap centre, from each env's start."""
        from dextog_dist.sim.envs import yaw_matrix

        u, p = self.u, self.p
        centre = u.object_model.label_point("cap_centre", 0.0)[0].double()
        place = u.placement[idx].double()
        world = (yaw_matrix(place[:, 2]) @ centre) + torch.cat([place[:, :2], torch.zeros(len(idx), 1).double()], 1)
        for row, s6, c in zip(idx.tolist(), u.goal[idx, :6].double().numpy(), world.numpy()):
            a = twist_actions(s6, c, p.twist_rad, p.act, max_steps=HORIZON - p.close)  # the cap has no lift
            self._set_twist(row, torch.as_tensor(a, dtype=torch.float32))

    def action(self, k: torch.Tensor) -> torch.Tensor:
        """n,28 normalised actions for the envs at control steps ``k`` (n)."""
        p, n_lift = self.p, self.n_lift
        k = torch.as_tensor(k).reshape(-1).cpu().long()
        a = torch.zeros(len(k), 6 + self.close_step.shape[1])
        closing = k < p.close
        a[closing, 6:] = self.close_step[closing]
        lifting = (k >= p.close) & (k < p.close + n_lift)
        a[lifting, 2] = p.lift_m / max(p.lift, 1) / ROOT_DELTA_M
        j = k - p.close - n_lift
        acting = (j >= 0) & (j < self.n_act)
        if self.u.task.task_oriented and acting.any():
            if self.u.task.id == "cap_twist":
                a[acting, :6] = self.twist_step[acting, j[acting]]
            else:
                a[acting, 6:] = self.press_step[acting]
        return a.clamp(-1, 1)


def scripted_episode(env, grasp_index: int, seed: int = 0, params: ScriptParams | None = None,
                     jitter: tuple[float, float] | None = None, fresh: bool = True) -> dict:
    """Run one episode from grasp ``grasp_index`` (its root pose perturbed by up to ``jitter`` =
    (m, rad) from the seed's RNG when given, see ``sim.envs.SEED_JITTER_M``); returns success
    and the last reward terms. ``fresh``: in a rebuilt scene (see ``sim.envs``), so
    that the outcome is the grasp's and not the previous episode's."""
    u = env.unwrapped
    options = {"grasp_index": grasp_index, "reconfigure": bool(fresh)}
    if jitter is not None:
        options["start_jitter"] = jitter
    _, info = env.reset(seed=seed, options=options)
    plan = ScriptedPlan(env, params)
    plan.plan()
    total, last = 0.0, info
    while True:  # until the time limit (truncation) or success (ManiSkill terminates on it)
        a = plan.action(u.elapsed_steps).reshape(env.action_space.shape)
        _, r, term, trunc, last = env.step(a)
        total += float(r.reshape(-1)[0])
        if bool(term.reshape(-1)[0]) or bool(trunc.reshape(-1)[0]):
            break
    return {"success": bool(last["success"].reshape(-1)[0]), "return": total,
            **{k: float(last[k].reshape(-1)[0]) for k in ("r_t", "r_l", "r_c", "p_d", "rise", "theta")}}


def start_seeds(seeds) -> list[int]:
    """A verification's start seeds: an int k means 0..k-1, a sequence is taken as it is."""
    out = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not out or any(s < 0 for s in out):
        raise ValueError(f"verification needs at least one non-negative start seed, got {seeds!r}")
    return out


def scripted_verify(env, seeds=1, progress: bool = False, params: ScriptParams | None = None,
                    jitter: tuple[float, float] = (SEED_JITTER_M, SEED_JITTER_RAD)) -> dict:
    """Every grasp of the env's table, one episode per start seed (``seeds``: k for 0..k-1, or
    the seeds) -> per-grasp success share (``params``: the phases, ``ppo.script``; None: the
    defaults). Each seed places the object (``sim.envs.PLACE_XY_M``) and perturbs the start by
    up to ``jitter`` (m, rad) from its own RNG; jitter None starts at the grasp exactly."""
    from tqdm import tqdm

    seeds = start_seeds(seeds)
    n = len(env.unwrapped.grasp_table)
    success = torch.zeros(n)
    returns = torch.zeros(n)
    for g in tqdm(range(n), desc="scripted verify", unit="grasp", disable=not progress):
        for s in seeds:
            r = scripted_episode(env, g, seed=s, params=params, jitter=jitter)
            success[g] += r["success"] / len(seeds)
            returns[g] += r["return"] / len(seeds)
    return {"success": success, "return": returns}
