"""Bootstrapped amplification end to end at toy scale: the log, the growing set, the dataset."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch


def test_amplify_logs_every_iteration_and_writes_a_dataset(thumb_at, shadow, tmp_path, capsys):
    from dextog_dist.cli import main
    from dextog_dist.dataset import read_dataset, write_dataset
    from dextog_dist.records import to_columns
    from dextog_dist.grasp.rules import rule_pass
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.records import GraspRecord, Provenance

    spray = ObjectModel.generated("spray_press", 0)
    top, _ = spray.label_points("button_top_surface", 0.0)
    targets = top[0].mean(0)[None] + torch.tensor([[0.0, 0.0, 0.0], [0.002, 0.0, 0.0], [0.0, 0.002, 0.0]])
    pose = thumb_at(shadow, targets)
    assert rule_pass("spray_press", shadow, spray, pose).all()
    rec = GraspRecord.create(pose, hand="shadow", object_id=spray.id, task="spray_press",
                             text="press the spray button", source=Provenance.RULE)
    ds = write_dataset(tmp_path / "rule", shadow, [(spray, "seen")], {spray.id: to_columns(rec)}, ["spray_press"])
    small = [f"diffusion.{k}" for k in ("object_points=64", "hand_points=16", "hidden=64", "units=1", "batch=3",
                                        "refine_steps=2", "sample_steps=3", "object_clouds=2")]
    args = ["amplify", str(ds), "--task", "spray_press", "--out", str(tmp_path / "amp"), "--iterations", "2",
            "--samples", "6", "--epochs", "2"]
    assert main(args + [a for k in small for a in ("--set", k)]) == 0
    rows = list(csv.DictReader((tmp_path / "amp" / "amplify_log.csv").open()))
    assert [int(r["iteration"]) for r in rows] == [0, 1, 2]
    assert int(rows[0]["valid"]) == 3 and all(int(r["sampled"]) == 6 for r in rows[1:])
    valid = [int(r["valid"]) for r in rows]
    assert valid == sorted(valid) and valid[-1] == 3 + sum(int(r["new_valid"]) for r in rows[1:])
    assert all(float(r["mean_variance"]) >= 0 and 0 <= float(r["mean_range"]) <= 1 for r in rows)
    out = read_dataset(tmp_path / "amp" / "dataset")
    cols = out.grasps(spray.id)
    assert (len(cols["trans"]) if cols else 0) == valid[-1] - 3
    if cols:  # the amplified grasps carry their Q1, the log its mean per iteration
        assert np.isfinite(cols["q1"]).all() and (cols["q1"] >= 0).all()
    assert "q1_new" in rows[1]
    # A second run into the same folder is refused before any work, the first run's files kept.
    log_before = (tmp_path / "amp" / "amplify_log.csv").read_bytes()
    capsys.readouterr()
    assert main(args + [a for k in small for a in ("--set", k)]) == 2
    assert "earlier amplification run" in capsys.readouterr().err
    assert (tmp_path / "amp" / "amplify_log.csv").read_bytes() == log_before
    with pytest.raises(SystemExit) as e:  # argparse refuses a task without a rule
        main(["amplify", str(ds), "--task", "lift_and_hold", "--out", str(tmp_path / "x")])
    assert e.value.code == 2


def test_amplify_from_a_checkpoint_onto_more_objects(thumb_at, shadow, tmp_path, capsys):
    """--init starts from a trained model (its networks, the run's training settings), --objects
    adds a seen object of the family to sample on; an unseen object or another family's is refused
    before any training."""
    from dextog_dist.cli import main
    from dextog_dist.dataset import read_dataset, write_dataset
    from dextog_dist.records import to_columns
    from dextog_dist.diffusion.train import read_meta
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.records import GraspRecord, Provenance

    spray = ObjectModel.generated("spray_press", 0)
    top, _ = spray.label_points("button_top_surface", 0.0)
    pose = thumb_at(shadow, top[0].mean(0)[None] + torch.tensor([[0.0, 0.0, 0.0], [0.002, 0.0, 0.0]]))
    rec = GraspRecord.create(pose, hand="shadow", object_id=spray.id, task="spray_press",
                             text="press the spray button", source=Provenance.RULE)
    ds = write_dataset(tmp_path / "rule", shadow, [(spray, "seen")], {spray.id: to_columns(rec)}, ["spray_press"])
    net = [f"diffusion.{k}" for k in ("object_points=64", "hand_points=16", "hidden=64", "units=1", "object_clouds=2")]
    assert main(["train", str(ds), "--out", str(tmp_path / "base"), "--epochs", "2", "--set", "diffusion.batch=2",
                 *[a for k in net for a in ("--set", k)]]) == 0
    # The run asks for another width: the checkpoint's networks win, the run's lr is used.
    run = ["--set", "diffusion.hidden=32", "--set", "diffusion.lr=1e-3", "--set", "diffusion.object_points=64",
           "--set", "diffusion.object_clouds=2", "--set", "diffusion.refine_steps=2", "--set", "diffusion.sample_steps=3"]
    args = ["amplify", str(ds), "--task", "spray_press", "--out", str(tmp_path / "amp"), "--iterations", "1",
            "--samples", "4", "--epochs", "1", "--min-steps", "3", "--init", str(tmp_path / "base")]
    assert main(args + ["--objects", "spray_press_002", *run]) == 0
    meta = read_meta(tmp_path / "amp" / "checkpoint")
    assert meta["config"]["hidden"] == 64 and meta["config"]["lr"] == 1e-3
    assert meta["step"] == 3  # two grasps at batch 256: one-step epochs, raised to --min-steps
    rows = list(csv.DictReader((tmp_path / "amp" / "amplify_log.csv").open()))
    assert int(rows[1]["sampled"]) == 4  # 2 per object, over both objects
    assert {o["id"] for o in read_dataset(tmp_path / "amp" / "dataset").objects} == {spray.id, "spray_press_002"}
    # --min-q1 asks for force closure as well: at 0.99 (Q1 is capped at 1) nothing gets in.
    args_q = [a if a != str(tmp_path / "amp") else str(tmp_path / "amp_q") for a in args]
    assert main(args_q + ["--min-q1", "0.99", *run]) == 0
    rows = list(csv.DictReader((tmp_path / "amp_q" / "amplify_log.csv").open()))
    assert int(rows[1]["new_valid"]) == 0 and int(rows[1]["valid"]) == 2
    for bad, why in (("spray_press_006", "unseen"), ("bottle_000", "not a spray_press")):
        capsys.readouterr()
        assert main(args + ["--objects", bad, *run]) == 2
        assert why in capsys.readouterr().err
    # dextog train --init: the same rule for a plain fine-tune; --init with --resume is refused.
    assert main(["train", str(ds), "--out", str(tmp_path / "ft"), "--epochs", "1", "--init", str(tmp_path / "base"),
                 *run]) == 0
    assert read_meta(tmp_path / "ft")["config"]["hidden"] == 64
    assert main(["train", str(ds), "--out", str(tmp_path / "ft"), "--init", str(tmp_path / "base"), "--resume"]) == 2
