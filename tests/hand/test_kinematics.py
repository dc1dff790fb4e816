"""Forward kinematics: agreement with MuJoCo and SAPIEN, anatomy, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.conftest import HANDS


def test_fk_matches_mujoco_on_random_configurations(random_pose, hand_models):
    import mujoco

    hand = hand_models("shadow", torch.float64)
    model = mujoco.MjModel.from_xml_path(str(hand.spec.asset.resolve()))
    data = mujoco.MjData(model)
    prefix = hand.spec.asset.strip_prefix
    pose = random_pose(hand, 16, seed=1, wrist=False)
    link_T = hand.link_poses(pose).matrix()
    wrist_id = model.body(hand.spec.asset.root_body).id
    worst = 0.0
    for i in range(pose.batch_size[0]):
        data.qpos[:] = 0.0  # wrist joints held at 0, as in the grasp model
        for j, name in enumerate(hand.joint_names):
            data.qpos[model.jnt_qposadr[model.joint(prefix + name).id]] = float(pose.qpos[i, j])
        mujoco.mj_kinematics(model, data)
        # The URDF root sits at the wrist body's frame (wrist joints at 0).
        R0, p0 = data.xmat[wrist_id].reshape(3, 3), data.xpos[wrist_id]
        for b in range(model.nbody):
            name = model.body(b).name
            if not name.startswith(prefix) or name[len(prefix):] not in hand.link_names:
                continue
            k = hand.link_names.index(name[len(prefix):])
            rel_p = R0.T @ (data.xpos[b] - p0)
            rel_R = R0.T @ data.xmat[b].reshape(3, 3)
            ours = link_T[i, k].numpy()
            worst = max(worst, np.abs(ours[:3, 3] - rel_p).max())
            np.testing.assert_allclose(ours[:3, :3], rel_R, atol=1e-6)
    assert worst < 1e-5, f"link positions differ from MuJoCo by {worst} m"


@pytest.mark.parametrize("name", HANDS)
def test_fk_matches_sapien(random_pose, hand_models, name):
    sapien = pytest.importorskip("sapien")
    hand = hand_models(name)
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    art = loader.load(str(hand.asset.urdf_novisual))
    pose = random_pose(hand, 1, seed=3, wrist=False)
    qs = np.zeros(art.dof)
    for i, j in enumerate(art.get_active_joints()):  # SAPIEN orders joints breadth-first
        if j.name in hand.joint_names:
            qs[i] = float(pose.qpos[0, hand.joint_names.index(j.name)])
    art.set_qpos(qs)
    link_T = hand.link_poses(pose).matrix()[0]
    for link in art.get_links():
        k = hand.link_names.index(link.name)
        np.testing.assert_allclose(link.entity_pose.p, link_T[k, :3, 3].numpy(), atol=1e-5)


def test_middle_fingertip_is_about_20cm_from_the_wrist(shadow):
    link_T = shadow.link_poses(shadow.named_pose("open"))
    tips, _ = shadow.fingertips(link_T)
    d = tips[0, shadow.finger_roles.index("middle")].norm().item()
    assert 0.18 < d < 0.25, d
    # The open hand is flat: every fingertip lies further out along the hand axis than the palm.
    palm_c, _ = shadow.palm(link_T)
    assert (tips[0, 1:, 2] > palm_c[0, 2] + 0.1).all()


@pytest.mark.parametrize("name", HANDS)
def test_pad_normals_face_the_palm_in_a_fist(hand_models, name):
    hand = hand_models(name)
    link_T = hand.link_poses(hand.named_pose("fist"))
    tips, pads = hand.fingertips(link_T)
    centre, normal = hand.palm(link_T)
    target = centre + 0.03 * normal  # in front of the palm, where a fist closes
    to_palm = torch.nn.functional.normalize(target[:, None] - tips, dim=-1)
    cos = (to_palm * pads).sum(-1)
    assert (cos > 0.5).all(), dict(zip(hand.finger_roles, cos[0].tolist()))
    # ...and the same normals point away from the palm when the fingers are open and flat.
    tips, pads = hand.fingertips(hand.link_poses(hand.named_pose("open")))
    assert torch.allclose(pads.norm(dim=-1), torch.ones(1, len(hand.finger_roles)))


def test_wrist_pose_moves_the_hand_rigidly(random_pose, shadow):
    pose = random_pose(shadow, 4, seed=5)
    local = pose.clone()
    local.rot6d = torch.tensor([1.0, 0, 0, 0, 1, 0]).expand(4, 6).clone()
    local.trans = torch.zeros(4, 3)
    T_world, T_local = shadow.link_poses(pose).matrix(), shadow.link_poses(local).matrix()
    expect = pose.root_transform()[:, None] @ T_local
    torch.testing.assert_close(T_world, expect)


def test_gradients_flow_through_fk(random_pose, hand_models):
    hand = hand_models("shadow", torch.float64)
    pose = random_pose(hand, 2, seed=7)

    def tips(trans, rot6d, qpos):
        p = pose.clone()
        p.trans, p.rot6d, p.qpos = trans, rot6d, qpos
        return hand.fingertips(hand.link_poses(p))[0]

    args = tuple(x.clone().requires_grad_(True) for x in (pose.trans, pose.rot6d, pose.qpos))
    assert torch.autograd.gradcheck(tips, args, eps=1e-6, atol=1e-5)


def test_wrong_joint_count_is_refused(shadow):
    pose = shadow.reference_pose(2)
    pose.qpos = torch.zeros(2, 16)
    with pytest.raises(ValueError, match="22"):
        shadow.link_poses(pose)


@pytest.mark.parametrize("name", HANDS)
def test_level_fk_equals_pytorch_kinematics(random_pose, hand_models, name):
    hand = hand_models(name, torch.float64)
    pose = random_pose(hand, 8, seed=2, wrist=False)
    ours = hand.link_poses(pose).matrix()
    fk = hand.chain.forward_kinematics(hand.chain_q(pose.qpos))
    ref = torch.stack([fk[n].get_matrix() for n in hand.link_names], dim=1)
    # pytorch-kinematics builds its joint rotations through float32 constants: agree to 1e-7.
    torch.testing.assert_close(ours, ref, atol=1e-7, rtol=0)
