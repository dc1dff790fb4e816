"""GraspTTA-TOG and UniDexGrasp-TOG through the same training, checkpoint and sampling code:
each learns two grasps of one bottle apart by their texts."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.config import DiffusionConfig
from dextog_dist.diffusion.train import build_model, load_checkpoint, train
from dextog_dist.pose import rot6d_to_matrix


def _angle(A, B):
    return torch.arccos(((A.transpose(-1, -2) @ B).diagonal(dim1=-2, dim2=-1).sum(-1).clamp(-1, 3) - 1) / 2)


@pytest.mark.parametrize("kind,cls,losses", [("grasptta", "GraspTTA", {"loss_pose", "loss_kl", "loss_contact"}),
                                             ("unidexgrasp", "UniDexGrasp", {"loss_rot", "loss_flow", "loss_contact"})])
def test_a_baseline_learns_two_texts_apart_and_round_trips(kind, cls, losses, tiny, two_grasps, shadow, objects,
                                                           tmp_path):
    pose, data = two_grasps(shadow, objects("bottle", 0))
    cfg = DiffusionConfig(**tiny, lr=1e-3, epochs=500, tta_steps=5, flow_steps=4)
    torch.manual_seed(0)
    model = build_model(kind, shadow, cfg, 16)
    stats = train(model, data, cfg, tmp_path, kind=kind, text_encoder="test", progress=False, checkpoint_seconds=1e9)
    assert set(stats) >= losses | {"loss"}
    loaded, meta = load_checkpoint(tmp_path, shadow)
    assert meta["kind"] == kind and type(loaded).__name__ == cls
    R_true = rot6d_to_matrix(pose.rot6d)
    for i in range(2):
        s = loaded.sample(data.clouds[0, 0], 16, data.text_emb[i], generator=torch.Generator().manual_seed(i))
        R = rot6d_to_matrix(s.rot6d)
        # the two grasps differ by a half turn: each text's samples turn like its own grasp
        assert (_angle(R, R_true[i]) < _angle(R, R_true[1 - i])).float().mean() > 0.8
        assert (s.trans - pose.trans[i]).norm(dim=-1).median() < 0.05
    a = loaded.sample(data.clouds[0, 0], 3, None, generator=torch.Generator().manual_seed(1))
    b = loaded.sample(data.clouds[0, 0], 3, None, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a.qpos, b.qpos) and torch.isfinite(a.trans).all()
