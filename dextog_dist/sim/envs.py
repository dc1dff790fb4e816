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
# Physics. A grasp holds when the contact solve is precise enough: in a sweep over 57 analytic
# grasps of five objects (35 pass the raw SAPIEN lift test), the scripted lift-and-hold passed
# 58% at 500 Hz with ManiSkill's defaults (15 position iterations, contact offset 2 cm), 61% at
# 500 Hz with a 5 mm contact offset, 19% at 100 Hz with the defaults, 47% at 100 Hz with 30
# iterations and 61% at 100 Hz with 50 iterations. 100 Hz with 50 iterations and the 5 mm
# offset costs 3.5 ms of physics per control step against 7.9 ms at 500 Hz with the defaults
# (the offset only widens the band where PhysX generates contacts; the hand moves < 1 cm per
# substep at the drive limits).
# Session 26 (runs/s26/sweep.py): scripted success on bench_ppo's candidates of object 0 (rule and
# lift test passed: stapler 72, spray press 110, trigger 44, cap 33, pen 23; lift-and-hold 31
# analytic bottle grasps) by physics Hz : position iterations:
#   100:10   0.17 0.03 0.23 0.33 0.00 0.68     100:100  0.96 0.67 0.52 0.79 0.13 0.81
#   100:20   0.47 0.33 0.43 0.64 0.00 0.74     100:150  0.94 0.69 0.50 0.76 0.04 0.81
#   100:50   0.86 0.57 0.55 0.73 0.04 0.81     100:200  0.94 0.75 0.52 0.79 0.00 0.87
#   20:50    0.38 0.06 0.30 0.45 0.00 0.74     200:50   0.92 0.70 0.50 0.76 0.04 0.81
#   40:50    0.63 0.36 0.52 0.76 0.00 0.77
# At 50 the contact solve has not converged: more held staplers and sprayers slip or drop than
# at 100. Success follows the iterations per simulated second (200:50 ~ 100:100), and beyond
# 10,000 of them only the spray press still gains. 100 costs ~1.75x the control step of 50
# (8 against 4.5 ms, runs/s26/iters.py). 4 velocity iterations instead of 1, at 50 / 100:
# stapler 0.85 / 0.96, spray press 0.64 / 0.68, cap 0.70 / 0.79 (kept at 1).
SIM_FREQ = 100
SOLVER_POSITION_ITERATIONS = 100
CONTACT_OFFSET_M = 0.005
# The speed (m/s) at which PhysX may push the object's base out of an overlap with the hand (the
# lift test bounds every object link at it, sim.lift). PhysX's default is unbounded: a final
# pose a few mm inside a sprayer sent it through the ground (1 of bench_ppo's 41 spray_trigger
# candidates of object 0 in the scripted verifier, 1-2 under other phase settings; 40 m down by
# the episode's end).
# The moving part (cap, button, trigger, stapler arm) keeps PhysX's default. Session 27
# (runs/s27/depen_all.sh), scripted successes with unbounded / every link at 0.2 / every link
# at 1.0 / the base at 0.2: trigger_000 25 / 29 / 29 / 26 of 41, trigger_001 29 / 24 / 31 / 31
# of 47, cap 26 / 21 / 24 / 26 of 33, stapler 69 / 66 / 67 / 69 of 72, lift-and-hold 25 / 26 /
# 25 / 25 of 31, spray press 74 / 70 / 78 / 73 of 110; pooled 248 / 236 / 254 / 250 of 334.
# The differences are of the size by which any small change of the physics moves a set (the
# contact solve is chaotic: which grasps succeed shifts by a few either way); the base bound
# keeps the pooled figure and no object leaves through the ground. ``None``: unbounded.
MAX_DEPENETRATION_M_S = 0.2

# Verification from several seeds: seed 0 starts the hand exactly at the grasp, every other
# seed from the grasp perturbed by up to this much (a translation uniform in a cube of this half
# width, a rotation about a random axis through the hand root of up to this angle), drawn from
# the episode RNG: a grasp that holds only from its exact pose is fragile, and without a
# perturbation every seed replays the same deterministic episode. (Reset option
# ``start_jitter=(m, rad)``; training resets start exactly.)
SEED_JITTER_M = 0.002
SEED_JITTER_RAD = 0.02

# An episode on the CPU backend depends on the episodes before it: PhysX keeps state that a
# reset's poses and velocities do not clear (not the object's root velocity: zeroing it, or
# parting hand and object for a physics step first, leaves the difference). Session 28
# (runs/s28/history.py): spray trigger grasp 1 of object 0 fails from a fresh env and succeeds
# after grasp 13's episode; three of three grasps end with a different return after another
# episode; one cap-twisting set of 33 scored 29 run one after the other and 26 with jittered
# episodes between its episodes. Fresh, the scripted sets of bench_ppo's candidates moved by up to
# 2 grasps (runs/s28/sets.sh: stapler 69 -> 69 of 72, spray press 73 -> 71 of 110, trigger 26 -> 28
# of 41, cap 26 -> 25 of 33, lift-and-hold 25 -> 25 of 31, pen 2 -> 2 of 23). A reset with
# ``options={"reconfigure": True}`` rebuilds the scene and reproduces the fresh env's episode
# exactly, for ~0.3-0.4 s (runs/s28/fresh_time.py: a trigger episode 1.4-1.6 s plain, 1.8-1.9 s
# fresh). Verification resets that way (``sim.scripted.scripted_episode``, ``rl.ppo.verify``),
# so a grasp's verdict is its own; training resets do not (the difference is noise there).

# Return springs of the objects' joints. Buttons (prismatic, N/m): stiff enough that gravity
# does not sag the part (~mm), whatever the object states: a pump's preload holds its head up,
# the 5-20 N/m the generated parts state would let it sink under its own weight. Hinges and caps
# (revolute, N m/rad): the spring the object's parts.json states (stapler arm 0.2, trigger 0.3,
# cap 0: a cap is held by its thread's friction, not sprung back), REVOLUTE_SPRING when it
# states none. Until session 6 every revolute joint had 0.5, which asks ~0.9 N m to turn a cap
# to theta 0.6 (60 N of pad friction on a 15 mm cap).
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

_registered = False


def register_env() -> str:
    """Register the environment id with ManiSkill (once per process)."""
    global _registered
    if _registered:
        return ENV_ID
    import sapien
    from mani_skill.envs.sapien_env import BaseEnv
    from mani_skill.utils.registration import register_env as ms_register
    from mani_skill.utils.structs.pose import Pose
    from mani_skill.utils.structs.types import SceneConfig, SimConfig

    from dextog_dist.grasp.pose import rot6d_to_matrix
    from dextog_dist.hand.model import HandModel
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.sim.agent import register_floating_hand
    from dextog_dist.sim.floating import ROOT_JOINTS, root_qpos
    from dextog_dist.sim.rewards import task_reward
    from dextog_dist.tasks import get_task, hand_clears_table

    @ms_register(ENV_ID, max_episode_steps=HORIZON, override=True)
    class DexTogEnv(BaseEnv):
        SUPPORTED_OBS_MODES = ("state", "state_dict", "none")

        def __init__(self, *args, task_id: str = "lift_and_hold", object_folder: str | None = None,
                     grasps=None, hand: str = "shadow", friction: float = 1.0, sim_freq: int = SIM_FREQ,
                     solver_iterations: int = SOLVER_POSITION_ITERATIONS,
                     max_depenetration_velocity: float | None = MAX_DEPENETRATION_M_S, **kwargs):
            if not (sim_freq > 0 and sim_freq % CONTROL_FREQ == 0):
                raise ValueError(f"sim_freq must be a positive multiple of the {CONTROL_FREQ} Hz control rate, got {sim_freq}")
            if not solver_iterations >= 1:
                raise ValueError(f"solver_iterations must be at least 1, got {solver_iterations}")
            if max_depenetration_velocity is not None and not max_depenetration_velocity > 0:
                raise ValueError(f"max_depenetration_velocity must be positive (m/s) or None, got {max_depenetration_velocity}")
            self.friction, self._physics_hz, self._solver_iterations = friction, sim_freq, int(solver_iterations)
            self._depenetration = max_depenetration_velocity
            self.task = get_task(task_id)
            if object_folder is None:
                raise ValueError("DexTOG-v1 needs object_folder")
            self.object_model = ObjectModel.load(Path(object_folder))
            if self.task.family is not None and self.object_model.family != self.task.family:
                raise ValueError(f"task {task_id!r} needs a {self.task.family} object, not {self.object_model.id}")
            self.hand_model = HandModel.from_name(hand)
            self.grasp_table = _grasp_table(self.hand_model, grasps, rot6d_to_matrix, root_qpos)
            uid = register_floating_hand(self.hand_model, friction=friction)
            centre = self.object_model.surface_points(0.0, 2048, seed=0)[0][0]
            self._centre_local = (centre.amin(0) + centre.amax(0)) / 2
            super().__init__(*args, robot_uids=uid, **kwargs)

        @property
        def _default_sim_config(self):
            return SimConfig(sim_freq=self._physics_hz, control_freq=CONTROL_FREQ,
                             scene_config=SceneConfig(solver_position_iterations=self._solver_iterations,
                                                      contact_offset=CONTACT_OFFSET_M))

        @property
        def _default_sensor_configs(self):
            return []

        @property
        def _default_human_render_camera_configs(self):
            return []

        def _load_agent(self, options: dict):
            super()._load_agent(options, sapien.Pose())

        def _load_scene(self, options: dict):
            b = self.scene.create_actor_builder()
            b.add_box_collision(sapien.Pose(p=[0, 0, -0.05]), half_size=[2.0, 2.0, 0.05])
            b.initial_pose = sapien.Pose()
            self.ground = b.build_static(name="ground")
            if not hand_clears_table(self.object_model.family):  # a held object's support: the object's alone
                self.ground.set_collision_group_bit(2, SUPPORT_IGNORE_BIT, 1)
                for link in self.agent.robot.links:
                    link.set_collision_group_bit(2, SUPPORT_IGNORE_BIT, 1)
            loader = self.scene.create_urdf_loader()
            loader.fix_root_link = self.task.fixed_base
            loader.set_material(self.friction, self.friction, 0.0)  # as the lift test: rubber on plastic
            builder = loader.parse(str(self.object_model.folder / "object_novisual.urdf"))["articulation_builders"][0]
            builder.initial_pose = sapien.Pose()
            self.obj = builder.build(name="object")
            if self._depenetration is not None:
                for body in self.obj.root._objs:  # the base link, one per parallel env
                    body.set_max_depenetration_velocity(float(self._depenetration))
            for j in self.obj.active_joints:  # sprung to rest (a stapler's spring, a pen's button)
                j.set_drive_properties(*joint_drive(j.type[0], self.object_model.joint.stiffness))
                j.set_drive_target(0.0)
            names = [j.name for j in self.agent.robot.active_joints]
            self._order = torch.tensor([names.index(n) for n in (*ROOT_JOINTS, *self.hand_model.joint_names)])
            self._palm = self.agent.robot.links_map[self.hand_model.spec.palm_link]

        def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
            b = len(env_idx)
            table = self.grasp_table
            if "grasp_index" in options:
                gi = torch.as_tensor(options["grasp_index"]).reshape(-1).expand(b)
            else:
                gi = torch.as_tensor(self._batched_episode_rng[env_idx].randint(0, len(table)), dtype=torch.long).reshape(b)
            self.obj.set_pose(Pose.create_from_pq(p=torch.zeros(b, 3), q=torch.tensor([[1.0, 0, 0, 0]]).expand(b, 4)))
            self.obj.set_qpos(torch.zeros(b, self.obj.max_dof))
            self.obj.set_qvel(torch.zeros(b, self.obj.max_dof))
            start = table[gi]
            if options.get("start_jitter") is not None:
                start = _jittered(start, self._batched_episode_rng[env_idx], *options["start_jitter"])
            q = torch.zeros(b, len(self._order))
            q[:, self._order] = start.float()
            self.agent.reset(q)
            self.agent.robot.set_qpos(q)
            self.agent.controller.reset()
            if not hasattr(self, "goal") or self.goal.shape[0] != self.num_envs:
                self.goal = torch.zeros(self.num_envs, table.shape[1])
                self.grasp_index = torch.zeros(self.num_envs, dtype=torch.long)
                self.h0 = torch.zeros(self.num_envs)
                self.theta0 = torch.zeros(self.num_envs)
            self.goal[env_idx] = start.float()  # where this episode's hand starts (the grasp, perturbed or not)
            self.grasp_index[env_idx] = gi
            self.h0[env_idx] = 0.0
            self.theta0[env_idx] = 0.0

        # ------------------------------------------------------------------ task state
        def _state(self):
            pose = self.obj.pose
            centre = pose.p + quat_rotate(pose.q, self._centre_local.to(pose.p))
            palm_link = self._palm.pose
            palm = palm_link.p + quat_rotate(palm_link.q, self.hand_model.palm_centre_local.to(pose.p))
            theta = self.object_model.theta(self.obj.qpos[:, 0].cpu()).to(pose.p)
            return {"centre": centre, "palm": palm, "theta": theta, "h": pose.p[:, 2]}

        def evaluate(self):
            s = self._state()
            terms = task_reward(self.task, s["theta"], self.theta0.to(s["h"]), s["h"], self.h0.to(s["h"]),
                                (s["palm"] - s["centre"]).norm(dim=-1))
            return {**terms, "theta": s["theta"], "rise": s["h"] - self.h0.to(s["h"]),
                    "palm_to_object": s["centre"] - s["palm"]}

        def _get_obs_extra(self, info: dict):
            # ManiSkill always hands the observation the info of the same state (step and reset
            # call get_info first), so the task state is read from it rather than recomputed.
            if "palm_to_object" not in info:
                info = self.evaluate()
            h = info["rise"]
            return dict(object_pose=self.obj.pose.raw_pose, object_qpos=self.obj.qpos, theta=info["theta"][:, None],
                        palm_to_object=info["palm_to_object"], rise=h[:, None], goal=self.goal.to(h))

        def compute_dense_reward(self, obs, action, info: dict):
            return info["reward"]

        def compute_normalized_dense_reward(self, obs, action, info: dict):
            a = self.task.reward
            return info["reward"] / (a.alpha_task + a.alpha_lift * a.h_max + a.alpha_complete)

    _registered = True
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
