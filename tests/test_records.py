"""The grasp record: construction, broadcasting, batching and key names."""

from __future__ import annotations

import pytest
import torch

from dextog_dist.grasp.pose import GraspPose
from dextog_dist.records import GraspRecord, Keys, Provenance


def _pose(n: int) -> GraspPose:
    return GraspPose(trans=torch.randn(n, 3), rot6d=torch.randn(n, 6), qpos=torch.rand(n, 22), batch_size=[n])


def _records(n=4, **kw) -> GraspRecord:
    args = dict(hand="shadow", object_id=[f"stapler_{i % 2}" for i in range(n)], task_id="stapler_click",
                text="press the top of the stapler", source=Provenance.ANALYTIC)
    args.update(kw)
    return GraspRecord.create(_pose(n), **args)


def test_create_broadcasts_scalars():
    r = _records(model_version=3, object_qpos=0.25)
    assert r.batch_size == (4,)
    assert list(r.task_id) == ["stapler_click"] * 4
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


def test_keys_address_the_tensordict_view():
    r = _records().with_metric("penetration_cm", torch.zeros(4))
    td = r.to_tensordict()
    assert td[Keys.TRANS].shape == (4, 3)
    assert td[Keys.QPOS].shape == (4, 22)
    assert td[Keys.PENETRATION_CM].shape == (4,)


def test_bad_records_are_refused():
    with pytest.raises(ValueError, match="provenance"):
        _records(source="magic")
    with pytest.raises(ValueError, match="3 values for 4"):
        _records(text=["a", "b", "c"])
    with pytest.raises(ValueError, match="1-D"):
        GraspRecord.create(GraspPose(trans=torch.zeros(2, 2, 3), rot6d=torch.zeros(2, 2, 6), qpos=torch.zeros(2, 2, 22),
                                     batch_size=[2, 2]), hand="shadow", object_id="o", task_id="t", text="x",
                           source=Provenance.RULE)
