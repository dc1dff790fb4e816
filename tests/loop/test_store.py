"""The replay store: durable adds, dedup by uid, verification updates, queries, replay on reopen."""

from __future__ import annotations

import numpy as np
import pytest

from dextog_dist.loop.store import GraspStore


def _cols(n, task="cap_twist", kind="task_oriented", source="rule", seed=0):
    g = np.random.default_rng(seed)
    return {"trans": g.normal(size=(n, 3)).astype(np.float32), "rot": np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)),
            "qpos": g.normal(size=(n, 22)).astype(np.float32), "object_qpos": np.zeros((n, 1), np.float32),
            "task": np.array([task] * n), "text": np.array(["twist it"] * n), "kind": np.array([kind] * n),
            "source": np.array([source] * n), "q1": np.full(n, np.nan, np.float32),
            "pen_cm": np.full(n, np.nan, np.float32), "success": np.full(n, -1, np.int8)}


def test_add_dedups_persists_and_replays(tmp_path):
    s = GraspStore(tmp_path)
    assert s.add("bottle_000", _cols(5)) == 5
    assert s.add("bottle_000", _cols(5)) == 0  # the same records again: a retried sampler
    assert s.add("bottle_000", _cols(3, seed=1)) == 3
    assert s.add("pen_000", _cols(2, task="pen_press", seed=2)) == 2
    assert len(s) == 10 and s.pending() == 10
    uids = s.query(object_id="bottle_000")["bottle_000"]["uid"][:4]
    s.set_success(uids, [1, 0, 1, 0])
    assert s.pending() == 6
    again = GraspStore(tmp_path)  # a restarted store (or a resumed driver) replays its segments
    assert len(again) == 10 and again.pending() == 6
    ok = again.query(status=1)["bottle_000"]
    assert set(ok["uid"]) == {uids[0], uids[2]} and set(ok["source"]) == {"verified"}
    assert again.counts()["verified_success"] == {"cap_twist": 2}
    assert set(again.query(task="pen_press")) == {"pen_000"}
    assert again.query(source="analytic") == {}


def test_add_refuses_missing_columns(tmp_path):
    c = _cols(2)
    del c["success"]
    with pytest.raises(ValueError, match="success"):
        GraspStore(tmp_path).add("bottle_000", c)


def test_a_damaged_segment_is_set_aside_and_the_rest_replayed(tmp_path):
    """A truncated segment (a full disk, a copy cut short) used to end every later --resume with
    a BadZipFile; it is now moved to quarantine/, named in counts(), and the other records stay."""
    s = GraspStore(tmp_path)
    s.add("bottle_000", _cols(3))
    s.add("pen_000", _cols(2, task="pen_press", seed=2))
    uids = s.query(object_id="bottle_000")["bottle_000"]["uid"]
    s.set_success(uids[:1], [1])
    segments = sorted((tmp_path / "segments").glob("*.npz"))
    assert len(segments) == 3
    damaged = segments[1]  # the pen's add
    damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])
    with pytest.warns(UserWarning, match=damaged.name):
        again = GraspStore(tmp_path)
    assert len(again) == 3 and set(again.query()) == {"bottle_000"}  # the bottle's records and its answer
    assert again.counts()["verified_success"] == {"cap_twist": 1}
    (q,) = again.counts()["quarantined"]
    assert q["file"].endswith(damaged.name) and "BadZipFile" in q["error"]
    assert not damaged.exists() and (tmp_path / "quarantine" / damaged.name).is_file()
    assert again.add("pen_000", _cols(2, task="pen_press", seed=2)) == 2  # the lost records can be made again
    third = GraspStore(tmp_path)  # reopened: nothing left to set aside, nothing lost since
    assert len(third) == 5 and third.counts()["quarantined"] == []
