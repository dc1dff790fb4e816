"""Dataset format v1: round trip, validation errors, and the rule filter over a dataset."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from dextog_dist.dataset import DatasetError, read_dataset, write_dataset
from dextog_dist.records import to_columns
from dextog_dist.records import GraspRecord, Provenance


def _pen_grasps(hand, pen, n_on: int = 3, n_off: int = 5) -> GraspRecord:
    """n_on poses with the thumb tip on the pen button, n_off poses half a metre away."""
    button, _ = pen.label_points("button_top_surface")
    target = button[0, :n_on]
    pose = hand.named_pose("open", n_on + n_off)
    tips, _ = hand.fingertips(hand.link_poses(pose))
    trans = torch.cat((target - tips[:n_on, 0], torch.full((n_off, 3), 0.5)))
    pose.trans = trans
    return GraspRecord.create(pose, hand=hand.spec.name, object_id=pen.id, task="lift_and_hold",
                              text="grasp the pen", source=Provenance.ANALYTIC).with_metric("q1", torch.rand(n_on + n_off))


@pytest.fixture()
def small_dataset(tmp_path: Path, shadow, objects):
    pen, bottle = objects("pen", 0), objects("bottle", 0)
    rec = _pen_grasps(shadow, pen)
    root = write_dataset(tmp_path / "ds", shadow, [(pen, "seen"), (bottle, "unseen")],
                         {pen.id: to_columns(rec)}, ["lift_and_hold", "pen_press"])
    return root, rec


def test_round_trip(small_dataset):
    root, rec = small_dataset
    ds = read_dataset(root)
    assert ds.hand["joints"][:2] == ["FFJ3", "FFJ2"] and len(ds.hand["joints"]) == 22
    assert [o["split"] for o in ds.objects] == ["seen", "unseen"]
    assert (root / "hand" / "hand.urdf").is_file() and (root / "objects" / "pen_000" / "parts.json").is_file()
    back = ds.records("pen_000")
    torch.testing.assert_close(back.pose.trans, rec.pose.trans)
    torch.testing.assert_close(back.pose.rotation(), rec.pose.rotation(), atol=1e-6, rtol=0)
    torch.testing.assert_close(back.metrics["q1"], rec.metrics["q1"])
    cols = ds.grasps("pen_000")
    assert cols["kind"].tolist() == ["task_agnostic"] * 8 and (cols["success"] == -1).all()
    assert np.isnan(cols["pen_cm"]).all()
    assert ds.grasps("bottle_000") == {}
    # The hand URDF in the dataset names only files inside it.
    text = (root / "hand" / "hand.urdf").read_text()
    assert "/root/" not in text and "meshes/" in text


def _mutate_npz(path: Path, **changes):
    with np.load(path) as z:
        cols = {k: z[k] for k in z.files}
    cols.update(changes)
    np.savez(path, **cols)


@pytest.mark.parametrize("how,match", [
    ("truncate", "unreadable"),
    ("bad_kind", "kind has values"),
    ("bad_source", "source has values"),
    ("qpos_cols", "qpos has shape"),
    ("not_rotation", "not a rotation"),
    ("nan_trans", "non-finite"),
    ("missing_field", "missing fields"),
    ("version", "version 2"),
    ("format", "format"),
])
def test_reader_rejects_broken_datasets(small_dataset, how, match):
    root, _ = small_dataset
    npz = root / "grasps" / "pen_000.npz"
    if how == "truncate":
        npz.write_bytes(npz.read_bytes()[:300])
    elif how == "bad_kind":
        _mutate_npz(npz, kind=np.array(["task_agnostic"] * 7 + ["mystery"]))
    elif how == "bad_source":
        _mutate_npz(npz, source=np.array(["analytic"] * 7 + ["generated"]))
    elif how == "qpos_cols":
        _mutate_npz(npz, qpos=np.zeros((8, 16), np.float32))
    elif how == "not_rotation":
        _mutate_npz(npz, rot=np.full((8, 3, 3), 0.5, np.float32))
    elif how == "nan_trans":
        _mutate_npz(npz, trans=np.full((8, 3), np.nan, np.float32))
    elif how == "missing_field":
        with np.load(npz) as z:
            cols = {k: z[k] for k in z.files if k != "success"}
        np.savez(npz, **cols)
    else:
        m = json.loads((root / "manifest.json").read_text())
        m.update(version=2) if how == "version" else m.update(format="other")
        (root / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=match):
        read_dataset(root)


def test_writer_refuses_to_clobber_and_replaces_atomically(small_dataset, shadow, objects):
    root, rec = small_dataset
    pen = objects("pen", 0)
    with pytest.raises(DatasetError, match="exists"):
        write_dataset(root, shadow, [(pen, "seen")], {}, ["lift_and_hold"])
    write_dataset(root, shadow, [(pen, "seen")], {pen.id: to_columns(rec[:2])}, ["lift_and_hold"], overwrite=True)
    assert len(read_dataset(root).grasps("pen_000")["trans"]) == 2
    assert sorted(p.name for p in root.parent.iterdir()) == ["ds"]  # no staging folder left behind


def test_filter_keeps_the_thumb_on_button_grasps(small_dataset, tmp_path: Path):
    from dextog_dist.cli import main

    root, _ = small_dataset
    out = tmp_path / "pen_rule"
    assert main(["filter", str(root), "--task", "pen_press", "--out", str(out)]) == 0
    report = json.loads((out / "filter_report.json").read_text())
    assert (report["candidates"], report["passed"]) == (8, 3)
    ds = read_dataset(out)
    cols = ds.grasps("pen_000")
    assert cols["source"].tolist() == ["rule"] * 3 and cols["kind"].tolist() == ["task_oriented"] * 3
    assert cols["task"].tolist() == ["pen_press"] * 3 and all(len(t) > 5 for t in cols["text"])
    assert [o["id"] for o in ds.objects] == ["pen_000"]  # only the task's family
