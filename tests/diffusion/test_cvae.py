"""The CVAE baseline through the same training, checkpoint and sampling code."""

from __future__ import annotations

import torch

from dextog_dist.config import DiffusionConfig
from dextog_dist.diffusion.train import build_model, load_checkpoint, train


def test_cvae_overfits_two_texts_and_round_trips(tiny, two_grasps, shadow, objects, tmp_path):
    pose, data = two_grasps(shadow, objects("bottle", 0))
    cfg = DiffusionConfig(**tiny, lr=1e-3, epochs=600)
    torch.manual_seed(0)
    model = build_model("cvae", shadow, cfg, 16)
    stats = train(model, data, cfg, tmp_path, kind="cvae", text_encoder="test", progress=False, checkpoint_seconds=1e9)
    assert set(stats) >= {"loss", "loss_pose", "loss_kl", "loss_r"}
    loaded, meta = load_checkpoint(tmp_path, shadow)
    assert meta["kind"] == "cvae" and type(loaded).__name__ == "GraspCVAE"
    x_true = model.encode_pose(pose)
    for i in range(2):
        s = loaded.sample(data.clouds[0, 0], 8, data.text_emb[i], generator=torch.Generator().manual_seed(i))
        assert (torch.cdist(model.encode_pose(s), x_true).argmin(1) == i).all()
        assert (s.trans - pose.trans[i]).norm(dim=-1).median() < 0.04
    a = loaded.sample(data.clouds[0, 0], 3, None, generator=torch.Generator().manual_seed(1))
    b = loaded.sample(data.clouds[0, 0], 3, None, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a.qpos, b.qpos) and torch.isfinite(a.trans).all()
