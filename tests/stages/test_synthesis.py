"""The synthesis stage: one object's synthesis with the lift test, and the resumable
multi-object dataset run behind ``dextog synthesize``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


def test_lift_filter_keeps_only_grasps_that_lift(shadow, objects):
    from dextog_dist.config import load_config
    from dextog_dist.stages import synthesize

    cfg = load_config(None, ["synthesis.steps=20", "synthesis.batch=4", "synthesis.accept_fc=100",
                             "synthesis.accept_contact_mm=1000", "synthesis.accept_pen_sum_mm=1000",
                             "synthesis.accept_spen_mm=1000", "lift.batch=2"])
    out = synthesize(shadow, objects("bottle", 0), 4, cfg)
    assert out.counts["attempted"] == 4 and 0 <= out.counts["lifted"] <= out.counts["accepted"]
    assert (0 if out.record is None else out.record.batch_size[0]) == out.counts["lifted"]
    if out.record is not None:  # the kept grasps carry their metrics and enter as analytic records
        assert set(out.record.source) == {"analytic"} and (out.record.metrics["q1"] >= 0).all()
    assert synthesize(shadow, objects("bottle", 0), 4, cfg, lift=False).counts["lifted"] == -1


def test_synthesis_run_cut_off_keeps_finished_objects_and_resumes(shadow, objects, tmp_path: Path, monkeypatch):
    """The dataset is rewritten after every object: a run that dies on its second object leaves
    a valid dataset holding the first; --resume finishes it without synthesising the first again."""
    import pytest

    from dextog_dist.stages import synthesis
    from dextog_dist.config import load_config
    from dextog_dist.dataset import DatasetError, read_dataset

    cfg = load_config(None, ["synthesis.steps=10", "synthesis.batch=3", "synthesis.accept_fc=100",
                             "synthesis.accept_contact_mm=1000", "synthesis.accept_pen_sum_mm=1000",
                             "synthesis.accept_spen_mm=1000", "synthesis.lift_filter=false"])
    targets = [objects("bottle", 0), objects("pen", 0)]
    real, calls = synthesis.synthesize, []

    def dies_on_pen(hand, obj, *a, **kw):
        calls.append(obj.id)
        if obj.id == "pen_000":
            raise KeyboardInterrupt  # the run cut off mid-object
        return real(hand, obj, *a, **kw)

    out = tmp_path / "ds"
    monkeypatch.setattr(synthesis, "synthesize", dies_on_pen)
    with pytest.raises(KeyboardInterrupt):
        synthesis.synthesize_dataset(shadow, targets, 3, cfg, out, progress=False, report=lambda s: None)
    ds = read_dataset(out)
    assert [o["id"] for o in ds.objects] == ["bottle_000"]
    first = ds.grasps("bottle_000")
    assert (out / "logs" / "bottle_000_synthesis.csv").is_file()
    # The folder exists now: neither --resume nor --overwrite is refused before any work.
    calls.clear()
    with pytest.raises(DatasetError, match="--resume"):
        synthesis.synthesize_dataset(shadow, targets, 3, cfg, out, progress=False, report=lambda s: None)
    assert calls == []
    monkeypatch.setattr(synthesis, "synthesize", lambda hand, obj, *a, **kw: (calls.append(obj.id), real(hand, obj, *a, **kw))[1])
    r = synthesis.synthesize_dataset(shadow, targets, 3, cfg, out, resume=True, progress=False, report=lambda s: None)
    assert calls == ["pen_000"] and r["resumed"] == 1
    ds = read_dataset(out)
    assert [o["id"] for o in ds.objects] == ["bottle_000", "pen_000"]
    assert (ds.grasps("bottle_000")["trans"] == first["trans"]).all()  # kept, not recomputed
    assert (out / "logs" / "bottle_000_synthesis.csv").is_file() and (out / "logs" / "pen_000_synthesis.csv").is_file()
    # A dataset of other objects is not silently merged into.
    with pytest.raises(DatasetError, match="pen_000"):
        synthesis.synthesize_dataset(shadow, targets[:1], 3, cfg, out, resume=True, progress=False, report=lambda s: None)
    # An object regenerated since (its parts.json differs) is refused rather than mixed in.
    parts = out / "objects" / "bottle_000" / "parts.json"
    parts.write_text(parts.read_text().replace('"seed": 0', '"seed": 99'))
    with pytest.raises(DatasetError, match="bottle_000 differs"):
        synthesis.synthesize_dataset(shadow, targets, 3, cfg, out, resume=True, progress=False, report=lambda s: None)


def test_worker_processes_write_the_dataset_one_process_writes(shadow, objects, tmp_path):
    """synthesis.workers=2: two spawned processes with one torch thread each give the grasps
    this process gives with one thread, object for object (only the order they finish in may
    differ); the dataset lists the objects in the asked order."""
    import os

    import torch

    from dextog_dist.config import load_config
    from dextog_dist.dataset import read_dataset
    from dextog_dist.stages import synthesize_dataset

    if (os.cpu_count() or 1) // 2 != 1:
        pytest.skip("the workers' thread count (cores // 2) must be 1 to compare with a 1-thread run here")
    sets = ["synthesis.steps=15", "synthesis.batch=4", "synthesis.accept_fc=100", "synthesis.accept_contact_mm=1000",
            "synthesis.accept_pen_sum_mm=1000", "synthesis.accept_spen_mm=1000", "synthesis.lift_filter=false"]
    targets = [objects("bottle", 0), objects("spray_press", 0)]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        one = synthesize_dataset(shadow, targets, 4, load_config(None, sets), tmp_path / "one", progress=False,
                                 report=lambda s: None)
    finally:
        torch.set_num_threads(threads)
    two = synthesize_dataset(shadow, targets, 4, load_config(None, sets + ["synthesis.workers=2"]), tmp_path / "two",
                             progress=False, report=lambda s: None)
    assert one["grasps"] == two["grasps"] > 0
    a, b = read_dataset(tmp_path / "one"), read_dataset(tmp_path / "two")
    assert [o["id"] for o in b.objects] == ["bottle_000", "spray_press_000"]
    for oid in ("bottle_000", "spray_press_000"):
        for k in ("trans", "rot", "qpos", "q1"):
            np.testing.assert_array_equal(a.grasps(oid)[k], b.grasps(oid)[k])
    assert (tmp_path / "two" / "logs" / "spray_press_000_synthesis.csv").is_file()
