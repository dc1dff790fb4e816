"""Known grasps used as references by tests and benchmarks.

``bottle_side_wrap``: a Shadow side grasp of bottle_000 (generator version 3). Palm facing the
bottle's side (palm normal -> world -x, fingers -> world +y), palm centre 4 cm from the axis at
9 cm height, slid back along the fingers so the knuckles sit past the axis; joints from 150 Adam
steps pulling every distal and middle phalanx onto the surface from a thumb-opposed preshape.
It touches the bottle with 15 links, the fingers wrap past the far side and the thumb holds the
near side; it passes the lift test and the scripted verifier's lift.

``pen_held_pinch``: a Shadow pinch of pen_000 (generator version 4) from the held start
(``tasks.Task.support``): the index pad on the button, thumb and middle on the barrel, the hand's
lowest link 17 mm under the support's top. One of the guided pen grasps (128 attempts, seed 0,
rule and lift test passed) of docs/experiments/code-rules-tasks.md#e-pen-grip; the scripted pen
press succeeds from it at seed 0 and at two jittered seeds (theta 1.0 each).

``palm_down_over_top``: an open hand palm-down over an object's top (e.g. bottle_000's cap),
its finger pads pointing straight down: the table-pressing case of E_press and the lift test.
"""

from __future__ import annotations

import torch

from dextog_dist.pose import GraspPose

BOTTLE_WRAP_R = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
BOTTLE_WRAP_T = [0.0511, -0.124, 0.079]
BOTTLE_WRAP_Q = [0.292, 0.536, 0.896, 0.215, 0.349, 0.745, 0.753, 0.451, -0.28, 0.556, 0.866, 0.435,
                 0.0, -0.215, 0.092, 1.134, 0.266, 0.663, 0.09, -0.12, -0.477, -1.365]


PEN_HELD_R = [[0.947232, 0.248442, 0.202552], [0.189865, 0.07427, -0.978997], [-0.258267, 0.965795, 0.02318]]
PEN_HELD_T = [0.0208, 0.131631, 0.064335]
PEN_HELD_Q = [0.13303, 0.85578, 0.93828, 0.82816, 0.27803, 0.99295, 0.87816, 0.64154, -0.01194, 1.3838, 1.17909,
              0.73096, 0.00223, -0.01293, 1.47593, 1.08055, 0.92782, 0.65258, 0.75757, 0.10322, -0.00029, 0.0]

# A cap-twist grasp of bottle_000 from task-guided synthesis (Q1 0.088): every fingertip within
# 2 cm of the cap centre, no self-penetration.
CAP_TWIST_T = [-0.058, -0.0402, 0.0562]
CAP_TWIST_R = [[-0.897, -0.1013, 0.4303], [0.0472, -0.9898, -0.1345], [0.4395, -0.1003, 0.8926]]
CAP_TWIST_Q = [-0.2039, 0.923, 0.5249, 0.8874, 0.1666, 0.5054, 0.7991, 0.724, 0.349, 0.7216, 0.4553, 0.5648, 0.4528,
               0.1524, 0.2678, 0.9281, 0.7403, 0.4739, 1.0338, 0.1773, -0.3859, -0.0047]


def pen_held_pinch() -> GraspPose:
    """The held pen pinch of the module docstring (one grasp)."""
    return GraspPose.from_matrix(torch.tensor([PEN_HELD_R]), torch.tensor([PEN_HELD_T]), torch.tensor([PEN_HELD_Q]))


def bottle_side_wrap(n: int = 1, jitter_m: float = 0.0, jitter_rad: float = 0.0, seed: int = 0,
                     hand=None) -> GraspPose:
    """n copies of the grasp, optionally jittered (translation, joints); with ``hand`` the
    joints are clamped to its limits (a jittered joint at its limit would leave them)."""
    g = torch.Generator().manual_seed(seed)
    R = torch.tensor(BOTTLE_WRAP_R).expand(n, 3, 3).contiguous()
    t = torch.tensor(BOTTLE_WRAP_T) + jitter_m * torch.randn(n, 3, generator=g)
    q = torch.tensor(BOTTLE_WRAP_Q) + jitter_rad * torch.randn(n, len(BOTTLE_WRAP_Q), generator=g)
    if hand is not None:
        q = torch.maximum(torch.minimum(q, hand.joint_upper.cpu()), hand.joint_lower.cpu())
    return GraspPose.from_matrix(R, t, q)


def palm_down_over_top(hand, obj, height_m: float, fingers: tuple[int, ...]) -> GraspPose:
    """One open-hand pose, palm facing down, with the mean of the fingertips ``fingers``
    (indices into the hand's finger roles) at ``height_m`` above the object's highest surface
    sample (negative: into it), over the centre of the samples within 5 mm of that top."""
    from dextog_dist.pose import matrix_to_rot6d
    from dextog_dist.grasp.synthesis import _rotation_facing

    pts, _ = obj.surface_points(0.0, 2048, seed=0)
    top = float(pts[0][:, 2].max())
    centre = pts[0][pts[0][:, 2] > top - 0.005].mean(0)
    rot6d = matrix_to_rot6d(_rotation_facing(torch.tensor([[0.0, 0, 1]]), hand.palm_normal_local, torch.zeros(1)))
    q = torch.zeros(1, hand.num_joints)
    tips = hand.fingertips(hand.link_poses(GraspPose(trans=torch.zeros(1, 3), rot6d=rot6d, qpos=q, batch_size=[1])))[0]
    t = torch.tensor([centre[0], centre[1], top + height_m]) - tips[0, list(fingers)].mean(0)
    return GraspPose(trans=t[None], rot6d=rot6d, qpos=q, batch_size=[1])
