"""The grasp record: construction, broadcasting, batching and key names."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.pose import GraspPose
import numpy as np

from dextog_dist.records import Columns, GraspRecord, Provenance, concat, from_columns, relabel, take, to_columns


def _pose(n: int) -> GraspPose:
    return GraspPose(trans=torch.randn(n, 3), rot6d=torch.randn(n, 6), qpos=torch.rand(n, 22), batch_size=[n])


def _records(n=4, **kw) -> GraspRecord:
    args = dict(hand="shadow", object_id=[f"stapler_{i % 2}" for i in range(n)], task="stapler_click",
                text="press the top of the stapler", source=Provenance.ANALYTIC)
    args.update(kw)
    return GraspRecord.create(_pose(n), **args)


def test_create_broadcasts_scalars():
    r = _records(model_version=3, object_qpos=0.25)
    assert r.batch_size == (4,)
    assert list(r.task) == ["stapler_click"] * 4
    assert list(r.object_id) == ["stapler_0", "stapler_1", "stapler_0", "stapler_1"]
    assert r.model_version.tolist() == [3] * 4
    assert r.object_qpos.tolist() == [[0.25]] * 4
    per_grasp = _records(object_qpos=torch.arange(4.0))
    assert per_grasp.object_qpos[:, 0].tolist() == [0, 1, 2, 3]


def test_index_mask_and_cat_keep_fields_aligned():
    r = _records(6).with_metric("q1", torch.arange(6.0))
    picked = r[r.metrics["q1"] >= 3]
    assert list(picked.object_id) == ["stapler_1", "stapler_0", "stapler_1"]
    torch.testing.assert_close(picked.pose.trans, r.pose.trans[3:])
    both = torch.cat([r[:2], r[4:]])
    assert both.batch_size == (4,) and both.metrics["q1"].tolist() == [0, 1, 4, 5]


def test_columns_round_trip_with_one_spelling_and_dtype_per_field():
    r = _records().with_metric(Columns.PEN_CM, torch.tensor([0.1, 0.2, 0.3, 0.4]))
    r.verification.set(Columns.SUCCESS, torch.tensor([1, 0, -1, 1], dtype=torch.int8))
    cols = to_columns(r[:2])
    assert set(cols) == set(Columns.ALL)
    for k, dims in Columns.FLOAT.items():
        assert cols[k].dtype == np.float32 and cols[k].ndim == dims
    assert cols[Columns.SUCCESS].dtype == np.int8 and cols[Columns.SUCCESS].tolist() == [1, 0]
    assert np.isnan(cols[Columns.Q1]).all()  # not measured
    assert cols[Columns.KIND].tolist() == ["task_oriented"] * 2
    back = from_columns(cols, "shadow", "stapler_0")
    torch.testing.assert_close(back.pose.rotation(), r[:2].pose.rotation(), atol=1e-5, rtol=0)
    assert list(back.task) == ["stapler_click"] * 2 and "q1" not in back.metrics.keys()
    assert back.verification[Columns.SUCCESS].tolist() == [1, 0]


def test_column_helpers_select_join_and_relabel_rows():
    cols = to_columns(_records(4))
    both = concat([take(cols, np.array([True, False, True, False])), {}, take(cols, [3])])
    assert len(both[Columns.TRANS]) == 3 and both[Columns.TRANS][2].tolist() == cols[Columns.TRANS][3].tolist()
    re = relabel(both, task="lift_and_hold", source=Provenance.VERIFIED, success=1)
    assert re[Columns.KIND].tolist() == ["task_agnostic"] * 3 and re[Columns.SOURCE].tolist() == ["verified"] * 3
    assert re[Columns.SUCCESS].dtype == np.int8 and both[Columns.SOURCE].tolist() == ["analytic"] * 3  # a copy
    with pytest.raises(ValueError, match="2 texts for 3"):
        relabel(both, texts=["a", "b"])
    with pytest.raises(ValueError, match="unknown metric"):
        _records().with_metric("penetration_cm", torch.zeros(4))


def test_bad_records_are_refused():
    with pytest.raises(ValueError, match="provenance"):
        _records(source="magic")
    with pytest.raises(ValueError, match="3 values for 4"):
        _records(text=["a", "b", "c"])
    with pytest.raises(ValueError, match="1-D"):
        GraspRecord.create(GraspPose(trans=torch.zeros(2, 2, 3), rot6d=torch.zeros(2, 2, 6), qpos=torch.zeros(2, 2, 22),
                                     batch_size=[2, 2]), hand="shadow", object_id="o", task="t", text="x",
                           source=Provenance.RULE)
