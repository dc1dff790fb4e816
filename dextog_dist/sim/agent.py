"""The floating hand as a ManiSkill agent: 6 root joints + the hand's grasp joints, PD joint
position control with delta targets, self-collision off, gravity off on the hand (an arm would
carry it), the same friction as the lift test.

Agents are registered per hand (uid ``dextog_floating_<hand>``), built from the floating URDF
of ``sim.floating`` (visual-free unless a render device is used).
"""

from __future__ import annotations

from dextog_dist.sim.floating import ROOT_JOINTS, floating_urdf

_REGISTERED: dict[str, type] = {}

# Control: one action step moves the root targets by at most 1 cm / 0.05 rad and the finger
# targets by at most 0.1 rad, at the 20 Hz control rate below.
ROOT_DELTA_M = 0.01
ROOT_DELTA_RAD = 0.05
FINGER_DELTA_RAD = 0.1


def _direct_drive_config():
    """ManiSkill's PD joint position controller config, with drive targets set in one pass on CPU.

    On the CPU backend ManiSkill sets each joint's target through its batched joint wrapper
    (tensor conversions per joint: ~1 ms for the 28 joints of a control step, a tenth of the
    step); this sets the same targets on the PhysX joints directly. The GPU backend, where
    ManiSkill writes one tensor, is left to ManiSkill.
    """
    from mani_skill.agents.controllers import PDJointPosControllerConfig
    from mani_skill.agents.controllers.pd_joint_pos import PDJointPosController

    class DirectPDJointPosController(PDJointPosController):
        def set_drive_targets(self, targets):
            if self.scene.gpu_sim_enabled or targets.shape[0] != 1:
                return super().set_drive_targets(targets)
            for joint, value in zip(self.joints, targets[0].tolist()):
                joint._objs[0].set_drive_target(value)

    class DirectPDJointPosControllerConfig(PDJointPosControllerConfig):
        controller_cls = DirectPDJointPosController

    return DirectPDJointPosControllerConfig


def agent_uid(hand) -> str:
    return f"dextog_floating_{hand.spec.name}"


def register_floating_hand(hand, friction: float = 1.0, finger_stiffness: float = 30.0, finger_damping: float = 1.0,
                           finger_force_limit: float = 20.0, visual: bool = False) -> str:
    """Register (once per process) the floating-hand agent for ``hand``; returns its uid."""
    uid = agent_uid(hand)
    if uid in _REGISTERED:
        return uid
    from mani_skill.agents.base_agent import BaseAgent
    from mani_skill.agents.registration import register_agent

    DriveConfig = _direct_drive_config()
    hand_joints = list(hand.joint_names)
    urdf = str(floating_urdf(hand, visual=visual))

    class FloatingHand(BaseAgent):
        disable_self_collisions = True
        urdf_path = urdf
        urdf_config = dict(_materials=dict(pad=dict(static_friction=friction, dynamic_friction=friction,
                                                    restitution=0.0)),
                           link={name: dict(material="pad") for name in hand.link_names})
        grasp_joint_names = hand_joints

        @property
        def _controller_configs(self):
            root = DriveConfig(
                list(ROOT_JOINTS), lower=[-ROOT_DELTA_M] * 3 + [-ROOT_DELTA_RAD] * 3,
                upper=[ROOT_DELTA_M] * 3 + [ROOT_DELTA_RAD] * 3, stiffness=[1e5] * 3 + [1e4] * 3,
                damping=[1e3] * 3 + [1e2] * 3, force_limit=1e4, use_delta=True, use_target=True)
            fingers = DriveConfig(
                hand_joints, lower=-FINGER_DELTA_RAD, upper=FINGER_DELTA_RAD, stiffness=finger_stiffness,
                damping=finger_damping, force_limit=finger_force_limit, use_delta=True, use_target=True)
            return dict(pd_joint_delta_pos=dict(root=root, hand=fingers, balance_passive_force=False))

        def _after_loading_articulation(self):
            for link in self.robot.links:
                link.disable_gravity = True

    FloatingHand.uid = uid
    FloatingHand.__name__ = FloatingHand.__qualname__ = f"FloatingHand_{hand.spec.name}"
    register_agent(override=True)(FloatingHand)
    _REGISTERED[uid] = FloatingHand
    return uid
