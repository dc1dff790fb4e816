"""Training-set loading: task / source filters and the per-object cap."""

from __future__ import annotations

import pytest
import torch


def test_max_per_object_is_a_seeded_subset_per_dataset(shadow, objects, tmp_path):
    from dextog_dist.config import Config
    from dextog_dist.dataset import write_dataset
    from dextog_dist.records import to_columns
    from dextog_dist.diffusion.data import load_training_set
    from dextog_dist.grasp.examples import bottle_side_wrap
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.records import GraspRecord, Provenance

    bottle = objects("bottle", 0)
    rec = GraspRecord.create(bottle_side_wrap(6, 0.003, 0.03, seed=1, hand=shadow), hand="shadow", object_id=bottle.id,
                             task="lift_and_hold", text="pick up the bottle", source=Provenance.ANALYTIC)
    a = write_dataset(tmp_path / "a", shadow, [(bottle, "seen")], {bottle.id: to_columns(rec)}, ["lift_and_hold"])
    rec2 = GraspRecord.create(bottle_side_wrap(2, 0.003, 0.03, seed=2, hand=shadow), hand="shadow", object_id=bottle.id,
                              task="lift_and_hold", text="hold the bottle", source=Provenance.ANALYTIC)
    b = write_dataset(tmp_path / "b", shadow, [(bottle, "seen")], {bottle.id: to_columns(rec2)}, ["lift_and_hold"])
    enc = TextEncoder.from_config(Config().text)

    def load(**kw):
        return load_training_set([a, b], shadow, enc, 32, 1, **kw)

    assert len(load()) == 8
    capped = load(max_per_object=3)
    assert len(capped) == 3 + 2  # the cap is per dataset: b's two stay
    again, other = load(max_per_object=3), load(max_per_object=3, seed=5)
    assert torch.equal(capped.grasps["trans"], again.grasps["trans"])  # seeded
    full = load().grasps["trans"][:6]
    picked = capped.grasps["trans"][:3]
    assert all(any(torch.equal(p, f) for f in full) for p in picked)  # a subset of a's rows
    # a random subset, not the first rows: at least one of two seeds picks something else
    assert not torch.equal(picked, full[:3]) or not torch.equal(other.grasps["trans"][:3], full[:3])
    with pytest.raises(ValueError, match="max_per_object"):
        load(max_per_object=0)
