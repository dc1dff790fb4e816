"""ManiSkill tasks for DexTOG: one environment class, parameterised by the task id (the five
task-oriented tasks and lift-and-hold), the object folder and the grasp records to start from.

Episode: the object at rest at the origin (its base frame on the ground; fixed for cap twisting;
for a task that starts held, ``tasks.Task.support``, the pen's, the ground touches the object
only, so the hand can hold it from below), the floating hand set at one of the grasps (drawn
with the episode RNG, or ``options["grasp_index"]``) and its drive targets there; 100 control
steps at 20 Hz (physics SIM_FREQ).
Observation (state): hand qpos/qvel (the agent's), object base pose, object joint value and
theta, the palm centre relative to the object centre, the object's rise, and the starting grasp
(root joints + grasp joints: the goal a goal-conditioned policy reads). Reward and success:
``sim.rewards.task_reward`` with the task's constants.

Runs on ``sim_backend="physx_cpu"`` with ``render_backend="none"`` here (num_envs = 1 per
process) and on ``physx_cuda`` with many parallel envs from the same code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

ENV_ID = "DexTOG-v1"
HORIZON = 100
CONTROL_FREQ = 20
# Physics: a grasp holds only when the contact solve converges; 100 Hz with 100 position
# iterations is where held staplers and sprayers stop slipping, at ~1.75x the step cost of 50
# (docs/experiments/code-sim-physics.md#e-env-physics).
SIM_FREQ = 100
SOLVER_POSITION_ITERATIONS = 100
CONTACT_OFFSET_M = 0.005
# The speed (m/s) at which PhysX may push the object's base out of an overlap with the hand (the
# lift test bounds every object link at it, sim.lift). Unbounded, a final pose a few mm inside a
# sprayer can send it through the ground; the moving part keeps PhysX's default. ``None``:
# unbounded (docs/experiments/code-sim-physics.md#e-depenetration).
MAX_DEPENETRATION_M_S = 0.2

# Verification from several seeds: seed 0 starts the hand exactly at the grasp, every other
# seed from the grasp perturbed by up to this much (a translation uniform in a cube of this half
# width, a rotation about a random axis through the hand root of up to this angle), drawn from
# the episode RNG: a grasp that holds only from its exact pose is fragile, and without a
# perturbation every seed replays the same deterministic episode. (Reset option
# ``start_jitter=(m, rad)``; training resets start exactly.)
SEED_JITTER_M = 0.002
SEED_JITTER_RAD = 0.02

# Placement (``tasks.Task.placement``): every episode stands the object at a yaw uniform in
# [-pi, pi) about the vertical, and a "random_on_ground" object (stapler, pen) also anywhere in a
# square of this half width on the ground, drawn from the episode RNG before the start jitter
# (so a seed fixes both). The grasp table is in the object's frame; the hand starts at the grasp
# carried by the placement. Reset option ``placement``: explicit (x, y, yaw) per env.
PLACE_XY_M = 0.05

# An episode on the CPU backend depends on the episodes before it (PhysX keeps state a reset
# does not clear), which moved verdicts by a few grasps per set. Verification therefore resets
# with ``options={"reconfigure": True}`` (a rebuilt scene, ~0.3-0.4 s), so a grasp's verdict is
# its own; training resets do not (docs/experiments/code-sim-physics.md#e-fresh-resets).

# Return springs of the objects' joints. Buttons (prismatic, N/m): stiff enough that gravity
# does not sag the part (~mm), whatever the object states: a pump's preload holds its head up,
# the 5-20 N/m the generated parts state would let it sink under its own weight. Hinges and caps
# (revolute, N m/rad): the spring the object's parts.json states (stapler arm 0.2, trigger 0.3,
# cap 0: a cap is held by its thread's friction, not sprung back), REVOLUTE_SPRING when it
# states none (docs/experiments/code-sim-physics.md#e-springs).
PRISMATIC_SPRING = 3000.0
PRISMATIC_DAMPING = 20.0
REVOLUTE_SPRING = 0.5
REVOLUTE_DAMPING = 0.02


def joint_drive(joint_type: str, stated_stiffness: float | None) -> tuple[float, float]:
    """(stiffness, damping) of the drive that springs an object's joint back to rest."""
    if joint_type == "prismatic":
        return PRISMATIC_SPRING, PRISMATIC_DAMPING
    return (REVOLUTE_SPRING if stated_stiffness is None else stated_stiffness), REVOLUTE_DAMPING


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Vectors v (..., 3) rotated by unit quaternions q (..., 4; w x y z, SAPIEN's order).

    Two cross products (v + 2w (u x v) + 2 u x (u x v)): a fifth of the small-tensor work of
    ManiSkill's quaternion_apply, which builds and multiplies pure quaternions; it runs twice in
    every control step's task state.
    """
    w, u = q[..., :1], q[..., 1:]
    t = 2 * torch.linalg.cross(u, v.expand_as(u))
    return v + w * t + torch.linalg.cross(u, t)


def stated_stiffness(object_folder) -> float | None:
    """The joint stiffness an object folder's parts.json states (None when it states none)."""
    import json

    return json.loads((Path(object_folder) / "parts.json").read_text())["joint"].get("stiffness")


def hand_hits_support(object_folder) -> bool:
    """Whether the hand collides with what the object rests on (``tasks.Task.support``: a
    table, yes; a held object's stand-in support, no), from the folder's stated family."""
    import json

    from dextog_dist.tasks import hand_clears_table

    return hand_clears_table(json.loads((Path(object_folder) / "parts.json").read_text()).get("family"))


# Collision group 2 bit that the hand's links and a held object's support share: PhysX skips the
# pairs of shapes with a common bit there (ManiSkill's own ground-ignoring bit; 29 is its
# self-collision bit, which the hand also carries).
SUPPORT_IGNORE_BIT = 30

def register_env() -> str:
    """Register the environment id with ManiSkill: importing ``sim.task_env`` defines and
    registers the env class (mani_skill loads only where an env is built)."""
    import dextog_dist.sim.task_env  # noqa: F401

    return ENV_ID


def _jittered(start: torch.Tensor, rngs, metres: float, radians: float) -> torch.Tensor:
    """B,6+J starting grasps with each root pose perturbed from its env's episode RNG (``rngs``:
    ManiSkill's batched RNG for those envs): a translation uniform in [-metres, metres]^3 and a
    rotation about a uniformly random axis through the root by an angle uniform in
    [-radians, radians]. Finger joints are kept."""
    from scipy.spatial.transform import Rotation

    from dextog_dist.sim.floating import root_pose, root_qpos

    if not (metres >= 0 and radians >= 0):
        raise ValueError(f"start_jitter must be two non-negative numbers (m, rad), got {(metres, radians)}")
    q = start.double().clone()
    R, t = root_pose(q[:, :6].numpy())
    for i, rng in enumerate(rngs):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        dR = Rotation.from_rotvec(axis * rng.uniform(-radians, radians)).as_matrix()
        R[i], t[i] = dR @ R[i], t[i] + rng.uniform(-metres, metres, size=3)
    q[:, :6] = torch.as_tensor(root_qpos(R, t))
    return q.to(start.dtype)


def draw_placement(rngs, random_on_ground: bool) -> torch.Tensor:
    """B,3 placements (x m, y m, yaw rad), one from each env's episode RNG (``rngs``: a list, or
    ManiSkill's BatchedRNG)."""
    rngs = list(getattr(rngs, "rngs", rngs))
    out = torch.zeros(len(rngs), 3, dtype=torch.float64)
    for i, rng in enumerate(rngs):
        yaw = rng.uniform(-np.pi, np.pi)
        xy = rng.uniform(-PLACE_XY_M, PLACE_XY_M, size=2) if random_on_ground else np.zeros(2)
        out[i] = torch.tensor([xy[0], xy[1], yaw])
    return out


def yaw_matrix(yaw: torch.Tensor) -> torch.Tensor:
    """B,3,3 rotations about world z by ``yaw`` (B)."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    z, o = torch.zeros_like(yaw), torch.ones_like(yaw)
    return torch.stack([c, -s, z, s, c, z, z, z, o], dim=-1).reshape(-1, 3, 3)


def placed(start: torch.Tensor, place: torch.Tensor, inverse: bool = False) -> torch.Tensor:
    """B,6+J hand starts carried from the object's frame to the world by the placements ``place``
    (B,3: x, y, yaw), or back with ``inverse``. Finger joints are kept."""
    from dextog_dist.sim.floating import root_pose, root_qpos

    q = start.double().clone()
    R, t = root_pose(q[:, :6].numpy())
    Rz = yaw_matrix(place[:, 2].double()).numpy()
    p = np.concatenate([place[:, :2].double().numpy(), np.zeros((len(q), 1))], axis=1)
    if inverse:
        RzT = Rz.transpose(0, 2, 1)
        R, t = RzT @ R, np.einsum("bij,bj->bi", RzT, t - p)
    else:
        R, t = Rz @ R, np.einsum("bij,bj->bi", Rz, t) + p
    q[:, :6] = torch.as_tensor(root_qpos(R, t))
    return q.to(start.dtype)


def _grasp_table(hand, grasps, rot6d_to_matrix, root_qpos) -> torch.Tensor:
    """Grasps (a GraspPose, or a dataset's columns dict with trans/rot/qpos) -> G,6+J starts."""
    if grasps is None:
        raise ValueError("DexTOG-v1 needs grasps (a GraspPose or dataset columns) to start from")
    if isinstance(grasps, dict):
        R, t, q = np.asarray(grasps["rot"]), np.asarray(grasps["trans"]), np.asarray(grasps["qpos"])
    else:
        R = rot6d_to_matrix(grasps.rot6d).detach().double().numpy()
        t, q = grasps.trans.detach().double().numpy(), grasps.qpos.detach().double().numpy()
    if len(t) == 0:
        raise ValueError("DexTOG-v1 got an empty grasp set")
    if q.shape[1] != hand.num_joints:
        raise ValueError(f"grasps have {q.shape[1]} joints, hand {hand.spec.name!r} has {hand.num_joints}")
    return torch.as_tensor(np.concatenate([root_qpos(R, t), q], axis=1))


def make_env(task_id: str, object_folder, grasps, hand: str = "shadow", sim_backend: str = "physx_cpu",
             num_envs: int = 1, **kw):
    """gym.make of DexTOG-v1 with no rendering (the only mode without a render device)."""
    import gymnasium as gym

    register_env()
    return gym.make(ENV_ID, num_envs=num_envs, obs_mode="state", render_mode=None, sim_backend=sim_backend,
                    render_backend="none", control_mode="pd_joint_delta_pos", reward_mode="dense", task_id=task_id,
                    object_folder=str(object_folder), grasps=grasps, hand=hand, **kw)
