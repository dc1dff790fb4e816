"""DexTOG-v1, the ManiSkill env class (see ``sim.envs`` for the episode, observation and physics).

Importing this module registers the env id with ManiSkill, as ManiSkill's own task files do;
``sim.envs.register_env`` imports it where an env is built, so the rest of the library loads
without mani_skill.
"""

from __future__ import annotations

from pathlib import Path

import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.utils.registration import register_env as ms_register
from mani_skill.utils.structs.pose import Pose
from mani_skill.utils.structs.types import SceneConfig, SimConfig

from dextog_dist.hand.model import HandModel
from dextog_dist.objects.model import ObjectModel
from dextog_dist.pose import rot6d_to_matrix
from dextog_dist.sim.agent import register_floating_hand
from dextog_dist.sim.envs import (
    CONTACT_OFFSET_M,
    CONTROL_FREQ,
    ENV_ID,
    HORIZON,
    MAX_DEPENETRATION_M_S,
    SIM_FREQ,
    SOLVER_POSITION_ITERATIONS,
    SUPPORT_IGNORE_BIT,
    _grasp_table,
    _jittered,
    draw_placement,
    placed,
    joint_drive,
    quat_rotate,
)
from dextog_dist.sim.floating import ROOT_JOINTS, root_qpos
from dextog_dist.sim.rewards import task_reward
from dextog_dist.tasks import get_task, hand_clears_table


@ms_register(ENV_ID, max_episode_steps=HORIZON, override=True)
class DexTogEnv(BaseEnv):
    SUPPORTED_OBS_MODES = ("state", "state_dict", "none")

    def __init__(self, *args, task_id: str = "lift_and_hold", object_folder: str | None = None,
                 grasps=None, hand: str = "shadow", friction: float = 1.0, sim_freq: int = SIM_FREQ,
                 solver_iterations: int = SOLVER_POSITION_ITERATIONS,
                 max_depenetration_velocity: float | None = MAX_DEPENETRATION_M_S, random_placement: bool = True,
                 **kwargs):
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
        self.random_placement = bool(random_placement)  # the task's placement (sim.envs.PLACE_XY_M); False: at the origin
        self.set_grasps(grasps)
        uid = register_floating_hand(self.hand_model, friction=friction)
        centre = self.object_model.surface_points(0.0, 2048, seed=0)[0][0]
        self._centre_local = (centre.amin(0) + centre.amax(0)) / 2
        super().__init__(*args, robot_uids=uid, **kwargs)

    def set_grasps(self, grasps) -> None:
        """Start later episodes from these grasps (a GraspPose or dataset columns, object frame):
        one env serves many calls of a verifier (the next reconfiguring reset applies them)."""
        self.grasp_table = _grasp_table(self.hand_model, grasps, rot6d_to_matrix, root_qpos)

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
        rngs = self._batched_episode_rng[env_idx]
        if options.get("placement") is not None:
            place = torch.as_tensor(options["placement"], dtype=torch.float64).reshape(-1, 3).expand(b, 3)
        elif self.random_placement:
            place = draw_placement(rngs, self.task.placement == "random_on_ground")
        else:
            place = torch.zeros(b, 3, dtype=torch.float64)
        yaw = place[:, 2]
        quat = torch.stack([torch.cos(yaw / 2), 0 * yaw, 0 * yaw, torch.sin(yaw / 2)], dim=-1).float()
        p = torch.cat([place[:, :2], torch.zeros(b, 1, dtype=torch.float64)], dim=1).float()
        self.obj.set_pose(Pose.create_from_pq(p=p, q=quat))
        self.obj.set_qpos(torch.zeros(b, self.obj.max_dof))
        self.obj.set_qvel(torch.zeros(b, self.obj.max_dof))
        start_local = table[gi]
        if options.get("start_jitter") is not None:
            start_local = _jittered(start_local, rngs, *options["start_jitter"])
        start = placed(start_local, place)
        q = torch.zeros(b, len(self._order))
        q[:, self._order] = start.float()
        self.agent.reset(q)
        self.agent.robot.set_qpos(q)
        self.agent.controller.reset()
        if not hasattr(self, "goal") or self.goal.shape[0] != self.num_envs:
            self.goal = torch.zeros(self.num_envs, table.shape[1])
            self.start_local = torch.zeros(self.num_envs, table.shape[1])
            self.placement = torch.zeros(self.num_envs, 3)
            self.grasp_index = torch.zeros(self.num_envs, dtype=torch.long)
            self.h0 = torch.zeros(self.num_envs)
            self.theta0 = torch.zeros(self.num_envs)
        self.goal[env_idx] = start.float()  # where this episode's hand starts, in the world (placed, perturbed or not)
        self.start_local[env_idx] = start_local.float()  # the same in the object's frame
        self.placement[env_idx] = place.float()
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

