"""Kill the driver process itself (SIGKILL) in the middle of a run, then ``--resume``: every
record the store had acknowledged is still there, none is duplicated, the run finishes."""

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
# One xdist worker runs every Ray test, one after another: `ray stop` (the job test) stops every
# Ray process it can see, and the kill test classifies the machine's Ray processes by name.
pytestmark = pytest.mark.xdist_group("ray")
psutil = pytest.importorskip("psutil")
ROOT = Path(__file__).resolve().parents[2]


def _loop(run_dir: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "dextog_dist.loop", "--config", "configs/debug.yaml", "--set", f"run_dir={run_dir}",
            "--set", "loop.rounds=2", *extra]


def test_driver_sigkill_then_resume_loses_and_duplicates_nothing(tmp_path):
    from dextog_dist.loop.store import GraspStore

    run_dir = tmp_path / "run"
    segs = run_dir / "store" / "segments"
    proc = subprocess.Popen(_loop(run_dir), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    # Kill at the first verification answer the store acknowledged: mid round 0, round 1 to go.
    # (A wait, not a timing check: ~60 s when idle; over 240 s with a benchmark beside the suite.)
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None and not any(segs.glob("*_success.npz")):
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed: " + proc.stderr.read().decode()[-2000:]
    children = psutil.Process(proc.pid).children(recursive=True)  # its private Ray cluster
    # The cluster's core (GCS, raylet, workers) dies with the driver; Ray's dashboard and
    # runtime-env agents notice their raylet is gone only after a timeout (~60-90 s here), so
    # they are checked once more after the resumed run (waiting for them here would add that).
    agent_names = {"ray::DashboardAgent", "ray::RuntimeEnvAgent"}
    agents = [p for p in children if _name(p) in agent_names]
    core = [p for p in children if p not in agents]
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    _, core_alive = psutil.wait_procs(core, timeout=30)
    assert not core_alive, f"Ray processes outlived their killed driver: {[(p.pid, _name(p)) for p in core_alive]}"
    assert not (run_dir / "report.json").exists()  # it really died mid-run

    before = GraspStore(run_dir / "store").query()
    uid_before = {u: int(s) for c in before.values() for u, s in zip(c["uid"], c["success"])}
    assert any(s != -1 for s in uid_before.values())  # a verification answer was acknowledged

    r = subprocess.run(_loop(run_dir, "--resume"), cwd=ROOT, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stderr[-3000:]
    after = GraspStore(run_dir / "store")
    cols = after.query()
    uids = np.concatenate([c["uid"] for c in cols.values()])
    assert len(uids) == len(set(uids))  # nothing duplicated
    status = {u: int(s) for c in cols.values() for u, s in zip(c["uid"], c["success"])}
    assert set(uid_before) <= set(status)  # nothing acknowledged lost
    assert all(status[u] == s for u, s in uid_before.items() if s != -1)  # answers kept as given
    assert after.pending() == 0
    state = json.loads((run_dir / "loop_state.json").read_text())
    assert state["rounds_done"] == 2 and [row["round"] for row in state["log"]] == [0, 1]
    rep = json.loads((run_dir / "report.json").read_text())
    assert set(rep["ledger"]["roles"]) >= {"sampler", "verifier"}
    _, lingering = psutil.wait_procs(agents, timeout=120)
    assert not lingering, f"Ray agents of the killed run never exited: {[p.pid for p in lingering]}"


def _name(p) -> str:
    try:
        return p.name()
    except psutil.Error:  # exited meanwhile
        return ""
