"""The loop on a multi-node Ray cluster on this machine (a head and three workers inside a fresh
network namespace, ``cluster/local_cluster.sh start 3``), submitted with ``ray job submit``: the
roles land on the nodes that declare their resources, and a worker node whose raylet is killed
mid-run costs nothing acknowledged (the lost verifier restarts on the other verifier node, its
call is retried there, every record is in the store once, nothing is left pending)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray")
# With the other Ray tests on one xdist worker: one Ray cluster at a time.
pytestmark = pytest.mark.xdist_group("ray")
ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "cluster" / "local_cluster.sh"

# Head: the driver, the store and the learner; one sampler node; two verifier nodes (one spare
# slot, so a verifier whose node dies has somewhere to restart).
NODES = ['{"learner": 1, "store": 1}', '{"sampler": 1}', '{"verifier": 1}', '{"verifier": 1}']
# The debug preset, shrunk further (scripted labels over one start, four analytic grasps) so the
# job takes under a minute on two idle cores, and placed by the resources above.
OVERRIDES = ["loop.ray_address=auto", "loop.verifier=scripted", "verify.starts=1", "loop.analytic_per_object=4",
             "loop.verify_per_job=2", "loop.train_min_steps=2", "loop.placement_wait_s=60",
             "loop.samplers={num_cpus: 0.5, resources: {sampler: 1}}",
             "loop.verifiers={num_cpus: 0.5, resources: {verifier: 1}}",
             "loop.learner={num_cpus: 0.5, resources: {learner: 1}}", "loop.store={num_cpus: 0, resources: {store: 1}}"]
# GCS declares a node dead after period x threshold without an answer (Ray's default 3 s x 5):
# shortened so the test waits ~3-6 s rather than 15 s for the restart, with each check given 2 s
# so that a loaded machine's slow answer is not taken for a dead node.
FAST_FAILURE = {"RAY_health_check_period_ms": "1000", "RAY_health_check_timeout_ms": "2000",
                "RAY_health_check_failure_threshold": "3"}

# Runs inside the namespace: once the round has started (the fit is recorded and the rule
# records are out for verification), SIGKILL the raylet of the verifier's node and note what the
# store had acknowledged at that moment.
FAULT = textwrap.dedent("""
    import json, os, signal, subprocess, sys, time
    from pathlib import Path
    import numpy as np

    run, out = Path(sys.argv[1]), Path(sys.argv[2])
    deadline = time.time() + 500

    def fitted():
        try:
            return json.loads((run / "loop_state.json").read_text()).get("fitted", {}).get("round") == 0
        except (OSError, ValueError):
            return False

    while not fitted():
        assert time.time() < deadline, "the run never reached its round"
        time.sleep(0.05)
    t_fit = time.time()
    time.sleep(1.0)  # the verify call of the rule records is now running
    ls = lambda what: json.loads(subprocess.run(["ray", "list", what, "--format", "json", "--limit", "1000"],
                                               capture_output=True, text=True, check=True).stdout)
    (verifier,) = [a for a in ls("actors") if a["name"].endswith("/verifier-0") and a["state"] == "ALIVE"]
    node = verifier["node_id"]
    raylets = [int(p) for p in os.listdir("/proc") if p.isdigit()
               and f"--node_id={node}".encode() in Path(f"/proc/{p}/cmdline").read_bytes()]
    acked = set()
    for seg in sorted((run / "store" / "segments").glob("*_add.npz")):
        with np.load(seg) as z:
            acked |= set(z["uid"].tolist())
    os.kill(raylets[0], signal.SIGKILL)
    t_kill = time.time()
    nodes = {n["node_id"]: n["resources_total"] for n in ls("nodes")}
    out.write_text(json.dumps({"node": node, "t_fit": t_fit, "t_kill": t_kill, "acked": sorted(acked),
                               "nodes": nodes}))
""")


def _namespaces_work() -> str | None:
    """Why a namespace cluster cannot run here, or None."""
    for tool in ("unshare", "nsenter", "setsid", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed"
    for flags in (["-n", "-p", "-f", "--mount-proc"], ["-r", "-n", "-p", "-f", "--mount-proc"]):
        if subprocess.run(["unshare", *flags, "true"], capture_output=True).returncode == 0:
            return None
    return "network and PID namespaces are not allowed here (neither as root nor with unshare -r)"


def test_a_worker_node_killed_mid_job_loses_nothing(tmp_path):
    why = _namespaces_work()
    if why:
        pytest.skip(f"a multi-node cluster on one machine stays on loopback only inside a namespace: {why}")
    state = tempfile.mkdtemp(prefix="dxn-")  # short: Ray's socket paths have a length limit
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               DEXTOG_RAY_STATE=state, **FAST_FAILURE)
    run, fault, job_log = tmp_path / "run", tmp_path / "fault.json", tmp_path / "job.log"

    def sh(*args, timeout=300, **kw):
        return subprocess.run([str(SCRIPT), *args], cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=timeout, **kw)

    t0 = time.time()
    try:
        r = sh("start", "3", *NODES)
        assert r.returncode == 0, r.stderr[-3000:]
        t_up = time.time()
        # The installed project rather than a working-dir package (tests/loop/test_job.py runs
        # that path): in CI on 2026-12-22 the uploaded package's driver failed to import a module the
        # package holds ("No module named 'dextog_dist.loop.store'", at the store actor's start);
        # never reproduced here, alone or beside the suite's other tests.
        job = subprocess.Popen([str(SCRIPT), "submit", "--no-upload", "--", "python", "-m", "dextog_dist.loop",
                                "--config", str(ROOT / "configs" / "debug.yaml"), "--set", f"run_dir={run}",
                                *[a for o in OVERRIDES for a in ("--set", o)]],
                               cwd=ROOT, env=env, stdout=job_log.open("w"), stderr=subprocess.STDOUT, text=True)
        hit = None
        try:
            # The fault script waits for the round; a job that ends first is the failure to show
            # (its log), not a wait to the fault script's deadline.
            hit = subprocess.Popen([str(SCRIPT), "exec", "--", "python", "-c", FAULT, str(run), str(fault)], cwd=ROOT,
                                   env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            while hit.poll() is None and job.poll() is None:
                time.sleep(0.2)
            if hit.poll() is None:
                time.sleep(5.0)  # the round may have begun just before the job ended
            if hit.poll() is None:
                hit.kill()
                pytest.fail(f"the job ended before its round began (rc {job.returncode}):\n"
                            f"{job_log.read_text()[-4000:]}")
            out, _ = hit.communicate()
            assert hit.returncode == 0, out[-3000:]
            job.wait(timeout=600)
        finally:
            for p in (job, hit):
                if p is not None and p.poll() is None:
                    p.kill()
        log = job_log.read_text()
        assert job.returncode == 0 and "succeeded" in log, log[-4000:]
    finally:
        sh("stop", timeout=120)
        shutil.rmtree(state, ignore_errors=True)
    t_end = time.time()

    f = json.loads(fault.read_text())
    rep = json.loads((run / "report.json").read_text())
    roles = rep["ledger"]["roles"]
    where = {role: set(roles[role]["nodes"]) for role in ("learner", "sampler", "verifier", "synthesiser")}
    of = {res: {n for n, r in f["nodes"].items() if res in r} for res in ("learner", "sampler", "verifier")}
    # Placement by resources: the learner on the head, sampling (and synthesis, which takes the
    # samplers' resources) on the sampler node, verification on a verifier node: three nodes.
    assert where["learner"] == of["learner"] and where["sampler"] == where["synthesiser"] == of["sampler"]
    assert where["verifier"] <= of["verifier"] and len(set().union(*where.values())) == 3
    # The killed node's verifier came back on the other verifier node and did all the verifying.
    (spare,) = of["verifier"] - {f["node"]}
    assert where["verifier"] == {spare}
    assert roles["verifier"]["nodes"][spare]["actors"] == ["verifier-0"]

    from dextog_dist.loop.store import GraspStore

    store = GraspStore(run / "store")
    cols = store.query()
    uids = np.concatenate([c["uid"] for c in cols.values()])
    assert len(uids) == len(set(uids))  # no record twice
    assert set(f["acked"]) <= set(uids.tolist())  # everything acknowledged before the fault kept
    assert store.pending() == 0  # every candidate verified, the lost call's included
    assert rep["rounds"][0]["verified"] >= 1
    first = roles["verifier"]["nodes"][spare]["first_start"]
    figures = {"acknowledged_before_fault": len(f["acked"]), "records_after": int(len(uids)),
               "duplicates": int(len(uids) - len(set(uids))), "pending_after": store.pending(),
               "verified": rep["rounds"][0]["verified"], "calls_resent": roles["verifier"].get("resent", 0),
               # from the kill to the restarted verifier's first work: detection, restart, retry
               "restart_delay_s": round(first - f["t_kill"], 2),
               # the call in flight when its node died, redone: from its start to the kill
               "lost_work_s": round(f["t_kill"] - f["t_fit"], 2),
               "cluster_start_s": round(t_up - t0, 1), "job_s": rep["seconds"], "test_s": round(t_end - t0, 1)}
    print("multi-node figures:", json.dumps(figures))
    assert figures["restart_delay_s"] < 120
