"""Crash-safe writes: a failure never leaves a partial file or destroys the old one."""

from __future__ import annotations

from pathlib import Path

import pytest

from dextog_dist.io import atomic_directory, atomic_write_bytes, atomic_write_text


def test_failed_write_keeps_the_old_file(tmp_path: Path):
    p = tmp_path / "out.txt"
    atomic_write_text(p, "old")
    with pytest.raises(TypeError):
        atomic_write_bytes(p, "not bytes")  # type: ignore[arg-type]
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["out.txt"]  # no temporary left behind


def test_atomic_directory_publishes_only_on_success(tmp_path: Path):
    target = tmp_path / "assets"
    with pytest.raises(RuntimeError), atomic_directory(target) as d:
        (d / "half.txt").write_text("x")
        raise RuntimeError("crash while building")
    assert not target.exists() and list(tmp_path.iterdir()) == []
    with atomic_directory(target) as d:
        (d / "done.txt").write_text("x")
    assert (target / "done.txt").read_text() == "x"


def test_written_files_get_normal_permissions(tmp_path: Path):
    import os

    p = atomic_write_text(tmp_path / "f.txt", "x")
    mask = os.umask(0)
    os.umask(mask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~mask


def test_atomic_write_csv_takes_every_key_and_skips_no_rows(tmp_path):
    from dextog_dist.io import atomic_write_csv

    assert atomic_write_csv(tmp_path / "none.csv", []) is None and not (tmp_path / "none.csv").exists()
    atomic_write_csv(tmp_path / "log.csv", [{"step": 0, "loss": 1.5}, {"step": 1, "loss": 1.0, "lr": 0.1}])
    assert (tmp_path / "log.csv").read_text().splitlines() == ["step,loss,lr", "0,1.5,", "1,1.0,0.1"]


def test_read_csv_parses_what_atomic_write_csv_wrote(tmp_path):
    from dextog_dist.io import atomic_write_csv, read_csv

    atomic_write_csv(tmp_path / "log.csv", [{"round": 0, "loss": 0.25, "task": "cap_twist"}, {"round": 1}])
    assert read_csv(tmp_path / "log.csv") == [{"round": 0, "loss": 0.25, "task": "cap_twist"},
                                              {"round": 1, "loss": "", "task": ""}]
