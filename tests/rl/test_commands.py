"""dextog verify (scripted) and dextog rl train on a small dataset."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("mani_skill")


def test_verify_and_rl_train_commands(shadow, objects, tmp_path):
    from dextog_dist.cli import main
    from dextog_dist.dataset import read_dataset, write_dataset
    from dextog_dist.records import to_columns
    from dextog_dist.pose import GraspPose
    from dextog_dist.records import GraspRecord, Provenance
    from dextog_dist.grasp.examples import BOTTLE_WRAP_Q as _WRAP_Q, BOTTLE_WRAP_R as _WRAP_R, BOTTLE_WRAP_T as _WRAP_T

    bottle = objects("bottle", 0)
    wrap = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([_WRAP_T]), torch.tensor([_WRAP_Q]))
    beside = GraspPose.from_matrix(torch.tensor([_WRAP_R]), torch.tensor([[_WRAP_T[0] + 0.03, _WRAP_T[1], _WRAP_T[2]]]),
                                   torch.zeros(1, 22))
    rec = GraspRecord.create(torch.cat([wrap, beside]), hand="shadow", object_id=bottle.id, task="lift_and_hold",
                             text="pick up the bottle", source=Provenance.ANALYTIC)
    ds = write_dataset(tmp_path / "d", shadow, [(bottle, "seen")], {bottle.id: to_columns(rec)}, ["lift_and_hold"])
    out = tmp_path / "verified"
    assert main(["verify", str(ds), "--task", "lift_and_hold", "--out", str(out), "--set", "verify.starts=2"]) == 0
    cols = read_dataset(out).grasps(bottle.id)
    assert cols["success"].tolist() == [1, 0] and cols["source"].tolist() == ["verified", "analytic"]
    assert cols["share"].tolist() == [1.0, 0.0] and cols["start_seed"].tolist() == [0, 0]
    assert cols["policy"].tolist() == [-1, -1]  # the scripted controller
    assert main(["verify", str(ds), "--task", "lift_and_hold", "--out", str(tmp_path / "held"), "--held-out",
                 "--set", "verify.starts=1"]) == 0
    assert read_dataset(tmp_path / "held").grasps(bottle.id)["start_seed"].tolist() == [1_000_000] * 2
    assert main(["rl", "train", "--task", "lift_and_hold", "--dataset", str(ds), "--out", str(tmp_path / "pol"),
                 "--set", "ppo.total_frames=200", "--set", "ppo.frames_per_batch=100", "--set", "ppo.minibatch=50",
                 "--set", "ppo.hidden=32", "--set", "ppo.sim_freq=100", "--set", "ppo.epochs=1"]) == 0
    assert (tmp_path / "pol" / "policy.safetensors").is_file()
    assert main(["verify", str(ds), "--task", "lift_and_hold", "--policy", str(tmp_path / "pol"), "--out",
                 str(tmp_path / "v2"), "--set", "verify.starts=1"]) == 0
    assert read_dataset(tmp_path / "v2").grasps(bottle.id)["policy"].tolist() == [200, 200]  # its frames
    assert main(["verify", str(ds), "--task", "lift_and_hold", "--policy", str(tmp_path), "--out",
                 str(tmp_path / "v4")]) == 2  # not a policy folder: one line, before any episode
    assert main(["verify", str(ds), "--task", "pen_press", "--out", str(tmp_path / "v3")]) == 2  # no pen grasps
