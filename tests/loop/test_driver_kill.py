"""Faults of the driver itself: SIGKILL at three points of a run (synthesis, mid round 0, mid
round 1 after its fit) and a store segment truncated, each followed by ``--resume``. The run
ends with the store of an uninterrupted run of the same seeds: the same records (uids) with the
same answers, nothing duplicated, nothing pending, and the killed driver's Ray processes gone."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray")
# With the other Ray tests on one xdist worker, one after another: beside another loop on two
# cores each takes twice as long, and the multi-node test's nodes missed their health checks.
pytestmark = pytest.mark.xdist_group("ray")
psutil = pytest.importorskip("psutil")
ROOT = Path(__file__).resolve().parents[2]
AGENTS = {"ray::DashboardAgent", "ray::RuntimeEnvAgent"}


def _loop(run_dir: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "dextog_dist.loop", "--config", "configs/debug.yaml", "--set", f"run_dir={run_dir}",
            "--set", "loop.rounds=2", "--set", "verify.starts=1", "--set", "loop.scripted_column=false", *extra]


def _answers(run_dir: Path) -> dict[str, int]:
    from dextog_dist.loop.store import GraspStore

    cols = GraspStore(run_dir / "store").query()
    uids = np.concatenate([c["uid"] for c in cols.values()]) if cols else np.zeros(0, str)
    assert len(uids) == len(set(uids)), "a record is in the store twice"
    return {str(u): int(s) for c in cols.values() for u, s in zip(c["uid"], c["success"])}


def _fitted_round(run_dir: Path) -> int:
    try:
        return int(json.loads((run_dir / "loop_state.json").read_text()).get("fitted", {}).get("round", -1))
    except (OSError, ValueError):
        return -1


def _name(p) -> str:
    try:
        return p.name()
    except psutil.Error:  # exited meanwhile
        return ""


def _run_until_killed(run_dir: Path, ready, resume: bool, agents: list) -> None:
    """Start the loop, SIGKILL it once ``ready(run_dir)`` holds; its Ray core must die with it."""
    proc = subprocess.Popen(_loop(run_dir, *(["--resume"] if resume else [])), cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    # A wait, not a timing check: a debug run takes ~60 s idle, several minutes beside a benchmark.
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None and not ready(run_dir):
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed: " + proc.stderr.read().decode()[-2000:]
    children = psutil.Process(proc.pid).children(recursive=True)  # its private Ray cluster
    # Ray's dashboard and runtime-env agents notice their raylet is gone only after a timeout
    # (~60-90 s); they are checked at the end rather than waited for here.
    agents += [p for p in children if _name(p) in AGENTS]
    core = [p for p in children if _name(p) not in AGENTS]
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    _, alive = psutil.wait_procs(core, timeout=30)
    assert not alive, f"Ray processes outlived their killed driver: {[(p.pid, _name(p)) for p in alive]}"
    assert not (run_dir / "report.json").exists()  # it really died mid-run


def test_three_kills_and_a_damaged_segment_resume_to_the_uninterrupted_run(tmp_path):
    ref = tmp_path / "ref"
    r = subprocess.run(_loop(ref), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    want = _answers(ref)
    assert any(s == 1 for s in want.values()) and any(s == 0 for s in want.values())

    run = tmp_path / "run"
    segs = run / "store" / "segments"
    agents: list = []
    _run_until_killed(run, lambda d: any(segs.glob("*_add.npz")), False, agents)  # synthesis
    _run_until_killed(run, lambda d: any(segs.glob("*_success.npz")), True, agents)  # mid round 0
    acknowledged = _answers(run)
    assert any(s != -1 for s in acknowledged.values())
    _run_until_killed(run, lambda d: _fitted_round(d) == 1, True, agents)  # mid round 1, after its fit
    last = sorted(segs.glob("*.npz"))[-1]  # a damaged segment: the write cut short by the kill
    last.write_bytes(last.read_bytes()[: last.stat().st_size // 2])
    r = subprocess.run(_loop(run, "--resume"), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    got = _answers(run)
    assert got == want  # the same records, the same answers, as without the faults
    assert all(got[u] == s for u, s in acknowledged.items() if s != -1)  # answers kept as first given
    rep = json.loads((run / "report.json").read_text())
    assert [q["file"].endswith(last.name) for q in rep["store"]["quarantined"]] == [True]
    assert (run / "store" / "quarantine" / last.name).is_file()
    state = json.loads((run / "loop_state.json").read_text())
    assert state["rounds_done"] == 2 and [row["round"] for row in state["log"]] == [0, 1]
    from dextog_dist.dataset import read_dataset

    a, b = read_dataset(ref / "dataset"), read_dataset(run / "dataset")
    for o in a.objects:
        ca, cb = a.grasps(o["id"]), b.grasps(o["id"])
        assert sorted(map(tuple, ca["trans"].round(6).tolist())) == sorted(map(tuple, cb["trans"].round(6).tolist()))
    _, lingering = psutil.wait_procs(agents, timeout=120)
    assert not lingering, f"Ray agents of the killed runs never exited: {[p.pid for p in lingering]}"
