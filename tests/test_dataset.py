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
    ("qpos_100_rad", "outside its limits"),
    ("trans_1000x", "from the object"),
    ("q1_inf", "q1 must be"),
    ("pen_negative", "pen_cm must be"),
    ("deleted_npz", "manifest lists 8 grasps"),
    ("rows_differ", "the manifest lists 8"),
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
    elif how == "qpos_100_rad":
        with np.load(npz) as z:
            q = z["qpos"].copy()
        q[3, 5] = 100.0
        _mutate_npz(npz, qpos=q)
    elif how == "trans_1000x":
        with np.load(npz) as z:
            _mutate_npz(npz, trans=z["trans"][:3].repeat(3, 0)[:8] * 1000)
    elif how == "q1_inf":
        _mutate_npz(npz, q1=np.full(8, np.inf, np.float32))
    elif how == "pen_negative":
        _mutate_npz(npz, pen_cm=np.full(8, -5.0, np.float32))
    elif how == "deleted_npz":
        npz.unlink()
    elif how == "rows_differ":
        with np.load(npz) as z:
            cols = {k: z[k][:5] for k in z.files}
        np.savez(npz, **cols)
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


def test_overwrite_replaces_only_a_dataset_and_never_the_input(small_dataset, tmp_path: Path, shadow, objects):
    """--overwrite once removed whatever folder --out named (notes included), and --out equal to
    the input replaced the dataset being read with its filtered subset."""
    from dextog_dist.cli import main

    root, rec = small_dataset
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("mine")
    before = (root / "grasps" / "pen_000.npz").read_bytes()
    assert main(["filter", str(root), "--task", "pen_press", "--out", str(notes), "--overwrite"]) == 2
    assert (notes / "todo.txt").read_text() == "mine"
    assert main(["filter", str(root), "--task", "pen_press", "--out", str(root), "--overwrite"]) == 2
    assert main(["verify", str(root), "--task", "pen_press", "--out", str(root / "inside"), "--overwrite"]) == 2
    assert (root / "grasps" / "pen_000.npz").read_bytes() == before and not (root / "inside").exists()
    with pytest.raises(DatasetError, match="not a dataset"):
        write_dataset(notes, shadow, [(objects("pen", 0), "seen")], {}, ["lift_and_hold"], overwrite=True)
    # Another dataset is replaced as asked, and the folder it publishes is readable by others.
    out = tmp_path / "rule"
    assert main(["filter", str(root), "--task", "pen_press", "--out", str(out)]) == 0
    assert main(["filter", str(root), "--task", "pen_press", "--out", str(out), "--overwrite"]) == 0
    assert out.stat().st_mode & 0o055 == 0o055 & ~_umask()


def _umask() -> int:
    import os

    m = os.umask(0)
    os.umask(m)
    return m


def test_an_interrupted_write_leaves_nothing_the_next_write_trips_on(small_dataset, shadow, objects):
    root, rec = small_dataset
    stale = root.parent / f".{root.name}.new.abc123"  # what a killed writer leaves beside the folder
    stale.mkdir()
    (stale / "half.npz").write_bytes(b"x")
    write_dataset(root, shadow, [(objects("pen", 0), "seen")], {"pen_000": to_columns(rec[:1])}, ["lift_and_hold"],
                  overwrite=True)
    assert not stale.exists() and len(read_dataset(root).grasps("pen_000")["trans"]) == 1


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


def test_a_v1_dataset_written_before_the_column_schema_still_reads(tmp_path: Path, shadow):
    """tests/data/dataset_v1_727dac5: written by the writer of commit 727dac5 (2026-12-21, before
    records.Columns and the manifest's per-object grasp counts); its hand meshes were removed to
    keep the repository small (the reader does not open them)."""
    import shutil

    from dextog_dist.records import Columns, from_columns
    from dextog_dist.stages import filter_dataset

    root = tmp_path / "old"
    shutil.copytree(Path(__file__).parent / "data" / "dataset_v1_727dac5", root)
    ds = read_dataset(root)
    assert "grasps" not in ds.objects[0]  # the old manifest has no counts: read as before
    cols = ds.grasps("pen_000")
    assert set(cols) == set(Columns.ALL) and cols[Columns.SUCCESS].tolist() == [1, 0, -1]
    np.testing.assert_allclose(cols[Columns.Q1], [0.1, 0.2, 0.0], rtol=1e-6)
    np.testing.assert_allclose(cols[Columns.PEN_CM], [0.0, 0.3, 0.0], rtol=1e-6)
    assert ds.grasps("bottle_000") == {}
    rec = from_columns(cols, "shadow", "pen_000")
    assert list(rec.task) == ["lift_and_hold"] * 3 and rec.verification[Columns.SUCCESS].tolist() == [1, 0, -1]
    rep = filter_dataset(root, "pen_press", tmp_path / "rule")  # the stages read it too
    assert (rep["candidates"], rep["passed"]) == (3, 2)
