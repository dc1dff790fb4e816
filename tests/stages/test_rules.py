"""The rule stage: which task-agnostic grasps pass a task's rule, relabelled as rule records."""

from __future__ import annotations

import json

import numpy as np
import torch


def _pen_columns(hand, pen, n_on: int, n_off: int) -> dict:
    """n_on open hands with the thumb tip on the pen's button, n_off half a metre away."""
    from dextog_dist.records import GraspRecord, Provenance, to_columns

    button, _ = pen.label_points("button_top_surface")
    pose = hand.named_pose("open", n_on + n_off)
    tips, _ = hand.fingertips(hand.link_poses(pose))
    pose.trans = torch.cat((button[0, :n_on] - tips[:n_on, 0], torch.full((n_off, 3), 0.5)))
    return to_columns(GraspRecord.create(pose, hand=hand.spec.name, object_id=pen.id, task="lift_and_hold",
                                         text="grasp the pen", source=Provenance.ANALYTIC))


def test_rule_filter_passes_the_thumb_on_the_button_and_relabels_those_rows(shadow, objects):
    from dextog_dist.records import Columns, relabel
    from dextog_dist.stages import rule_filter

    pen = objects("pen", 0)
    cols = _pen_columns(shadow, pen, 2, 3)
    passed, rec = rule_filter(shadow, pen, cols, "pen_press", seed=0)
    assert passed.tolist() == [True, True, False, False, False]
    assert rec[Columns.TASK].tolist() == ["pen_press"] * 2 and rec[Columns.SOURCE].tolist() == ["rule"] * 2
    assert rec[Columns.KIND].tolist() == ["task_oriented"] * 2 and (rec[Columns.SUCCESS] == -1).all()
    np.testing.assert_array_equal(rec[Columns.TRANS], cols[Columns.TRANS][:2])
    assert cols[Columns.SOURCE].tolist() == ["analytic"] * 5  # the input is left alone
    # Task-oriented rows are not candidates: they are some task's already.
    oriented = relabel(cols, task="pen_press")
    assert not rule_filter(shadow, pen, oriented, "pen_press")[0].any()


def test_filter_dataset_with_an_object_whose_candidates_all_fail(shadow, objects, tmp_path):
    """An object with candidates none of which passes used to crash the filter (empty index)."""
    from dextog_dist.dataset import read_dataset, write_dataset
    from dextog_dist.stages import filter_dataset

    pens = objects("pen", 0), objects("pen", 1)
    grasps = {pens[0].id: _pen_columns(shadow, pens[0], 2, 1), pens[1].id: _pen_columns(shadow, pens[1], 0, 3)}
    ds = write_dataset(tmp_path / "ds", shadow, [(p, "seen") for p in pens], grasps, ["lift_and_hold"])
    rep = filter_dataset(ds, "pen_press", tmp_path / "out")
    assert [(r["object"], r["candidates"], r["passed"]) for r in rep["objects"]] == [("pen_000", 3, 2), ("pen_001", 3, 0)]
    out = read_dataset(tmp_path / "out")
    assert len(out.grasps("pen_000")["trans"]) == 2 and out.grasps("pen_001") == {}
    assert json.loads((tmp_path / "out" / "filter_report.json").read_text())["passed"] == 2
