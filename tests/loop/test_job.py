"""`ray job submit` of the loop to a local head node on loopback (cluster/local_cluster.sh)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray")
# Every Ray test runs on one xdist worker, one after another: two loops side by side on two
# cores each take twice as long.
pytestmark = pytest.mark.xdist_group("ray")
ROOT = Path(__file__).resolve().parents[2]


def _pid_namespaces() -> bool:
    import shutil

    return shutil.which("unshare") is not None and any(subprocess.run(["unshare", *r, "-p", "-f", "--mount-proc", "true"], capture_output=True).returncode == 0
               for r in ([], ["-r"]))


@pytest.mark.skipif(not _pid_namespaces(), reason="no PID namespace here: the head would run outside one and its "
                    "`ray stop` would stop the other tests' Ray clusters too")
def test_job_submission_to_a_local_head(tmp_path):
    import tempfile

    state = tempfile.mkdtemp(prefix="dxr-")  # short: Ray's socket paths have a length limit
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               DEXTOG_RAY_STATE=state)
    script = str(ROOT / "cluster" / "local_cluster.sh")

    def sh(*args, timeout=300):
        return subprocess.run([script, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)

    try:
        assert sh("start").returncode == 0
        assert (Path(state) / "ns.mode").read_text().strip() == "pid"  # its `ray stop` sees this head alone
        r = sh("submit", "--", "python", "-m", "dextog_dist.loop", "--config", "configs/debug.yaml", "--set",
               "loop.ray_address=auto", "--set", f"run_dir={tmp_path / 'run'}")
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        assert "succeeded" in r.stdout + r.stderr
        assert (tmp_path / "run" / "dataset" / "manifest.json").is_file()
        assert sh("start", "1").returncode == 2  # a second cluster of the same state folder is refused
    finally:
        sh("stop", timeout=60)
