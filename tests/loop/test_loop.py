"""The closed loop end to end under the debug preset on a local loopback Ray cluster (shared by
the tests here), its resume, and bad input stopping it before any actor starts."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("ray")
import actors  # noqa: E402  (the actor factories the entry point hands the driver)
# Every Ray test runs on one xdist worker, one after another: two loops side by side on two
# cores each take twice as long.
pytestmark = pytest.mark.xdist_group("ray")


@pytest.fixture(scope="module")
def ray_cluster():
    from dextog_dist.loop.raylocal import local_ray

    with local_ray(2) as ray:
        yield ray


def _cfg(tmp_path, *extra):
    from dextog_dist.config import load_config

    return load_config("configs/debug.yaml", [f"run_dir={tmp_path}", *extra])


@pytest.fixture(scope="module")
def base_run(ray_cluster, tmp_path_factory):
    """One undisturbed debug run, shared: the export and resume checks read its folder, the
    fault test compares its own figures with this run's report (a debug run with the cluster
    start: 60-80 s on 2 cores)."""
    from dextog_dist.loop.driver import run

    folder = tmp_path_factory.mktemp("base")
    return folder, run(_cfg(folder), actors, progress=False)


def test_loop_runs_exports_and_resumes_without_loss_or_duplicates(base_run):
    from dextog_dist.dataset import read_dataset
    from dextog_dist.loop.driver import LoopError, run
    from dextog_dist.loop.store import GraspStore

    tmp_path, rep = base_run
    assert rep["store"]["by_source"]["analytic"]["lift_and_hold"] >= 1
    assert rep["rounds"][0]["verified"] >= 1  # the lenient debug rule leaves candidates to verify
    ds = read_dataset(tmp_path / "dataset")
    cols = ds.grasps("bottle_000")
    assert set(cols["kind"]) <= {"task_agnostic", "task_oriented"} and len(cols["trans"]) >= 1
    assert (tmp_path / "report.md").read_text().startswith("# DexTOG loop report")
    assert json.loads((tmp_path / "report.json").read_text())["objects"] == ["bottle_000"]
    # The labels are the task's PPO policy's, trained this round (100 frames on top of a fresh
    # one), over the debug preset's 2 starts; the scripted column ran on the same candidates.
    r0 = rep["rounds"][0]
    assert r0["cap_twist.ppo_frames"] == 100 and r0["cap_twist.policy_version"] == 100
    assert r0["cap_twist.verified"] == r0["verified"] and r0["cap_twist.scripted_succeeded"] >= 0
    done = cols["success"] >= 0
    assert done.any() and (cols["policy"][done] == 100).all() and (cols["start_seed"][done] == 0).all()
    assert set(np.round(cols["share"][done] * 2).tolist()) <= {0.0, 1.0, 2.0}  # shares of 2 starts
    assert ((cols["share"][done] >= 0.5) == (cols["success"][done] == 1)).all()
    policy = json.loads((tmp_path / "policies" / "cap_twist" / "policy.json").read_text())
    assert (policy["task"], policy["frames"], policy["loop_round"]) == ("cap_twist", 100, 0)
    md = (tmp_path / "report.md").read_text()
    assert "## Verification per round and task" in md and "| 0 | cap_twist | 100 | 100 |" in md
    before = GraspStore(tmp_path / "store")
    uids_before = np.concatenate([c["uid"] for c in before.query().values()])
    with pytest.raises(LoopError, match="--resume"):
        run(_cfg(tmp_path), actors, progress=False)
    run(_cfg(tmp_path), actors, resume=True, progress=False)
    after = GraspStore(tmp_path / "store")
    uids_after = np.concatenate([c["uid"] for c in after.query().values()])
    assert set(uids_before) <= set(uids_after)  # nothing acknowledged was lost
    assert len(uids_after) == len(set(uids_after))  # and nothing duplicated
    # analytic synthesis was not redone: the same analytic records
    assert after.counts()["by_source"]["analytic"] == before.counts()["by_source"]["analytic"]


def test_the_loop_runs_on_an_imported_partnet_bottle_named_in_loop_objects(ray_cluster, partnet_bottle, tmp_path):
    """A PartNet-Mobility bottle, imported once, runs the whole loop by its id alone (no
    generated object beside it): the actors find it through the registry the driver wrote."""
    from dextog_dist.dataset import read_dataset
    from dextog_dist.loop.driver import run
    from dextog_dist.objects.partnet import import_partnet

    oid = import_partnet(partnet_bottle(), "bottle", collision="vhacd", object_id="pm_loop_bottle").object_id
    rep = run(_cfg(tmp_path, "loop.families=[]", f"loop.objects=[{oid}]"), actors, progress=False)
    assert rep["objects"] == [oid]
    assert rep["store"]["by_source"]["analytic"]["lift_and_hold"] >= 1
    assert rep["rounds"][0]["cap_twist.verified"] >= 1
    ds = read_dataset(tmp_path / "dataset")
    assert ds.objects[0]["family"] == "bottle" and [o["id"] for o in ds.objects] == [oid]
    cols = ds.grasps(oid)
    done = cols["success"] >= 0
    assert done.any() and set(cols["task"][done]) == {"cap_twist"} and (cols["policy"][done] == 100).all()
    assert np.isfinite(cols["pen_cm"]).all()


def test_killing_a_sampler_and_a_verifier_mid_run_loses_nothing(ray_cluster, base_run, tmp_path):
    """Ray restarts a killed actor and retries the call it was serving: the run finishes with
    the same verified count as an undisturbed run of the same seeds."""
    import threading
    import time

    from dextog_dist.loop.driver import run, run_id
    from dextog_dist.loop.store import GraspStore

    base = base_run[1]  # the undisturbed run's report, as it finished (a later resume leaves the dict alone)
    cfg = _cfg(tmp_path / "kill")
    prefix = run_id(cfg)
    killed = []

    def killer():
        for role in ("sampler-0", "verifier-0"):
            deadline = time.time() + 120
            while time.time() < deadline:
                try:
                    h = ray_cluster.get_actor(f"{prefix}/{role}")
                except ValueError:
                    time.sleep(0.2)
                    continue
                time.sleep(0.5)
                ray_cluster.kill(h, no_restart=False)
                killed.append(role)
                break

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    rep = run(cfg, actors, progress=False)
    th.join(timeout=5)
    assert killed == ["sampler-0", "verifier-0"]
    assert rep["rounds"][0]["verified"] == base["rounds"][0]["verified"]
    assert rep["store"]["verified_success"] == base["store"]["verified_success"]
    store = GraspStore(tmp_path / "kill" / "store")
    assert store.pending() == 0  # every candidate got its answer despite the kills


def test_bad_input_fails_before_any_actor(broken_object, tmp_path):
    from dextog_dist.config import ConfigError
    from dextog_dist.loop.__main__ import main
    from dextog_dist.loop.driver import LoopError, plan

    with pytest.raises(ConfigError, match="families"):
        _cfg(tmp_path, "loop.families=[teapot]")
    assert main(["--config", "configs/debug.yaml", "--set", f"run_dir={tmp_path}", "--set",
                 "loop.tasks=[juggle]"]) == 2
    assert main(["--config", "configs/debug.yaml", "--set", f"run_dir={tmp_path}", "--set",
                 "loop.tasks=[lift_and_hold]"]) == 2
    assert main(["--config", "configs/debug.yaml", "--set", f"run_dir={tmp_path}", "--set",
                 f"loop.policies={{cap_twist: {tmp_path / 'no-policy'}}}"]) == 2  # a missing checkpoint
    # A policy folder of another task, or of an older format, stops the run with the folder named.
    from dextog_dist.config import PPOConfig
    from dextog_dist.rl.ppo import build_policy, save_policy

    actor, critic = build_policy(5, 3, 16, 0.1)
    save_policy(tmp_path / "pen-policy", actor, critic, PPOConfig(hidden=16), 5, 3, task="pen_press", hand="shadow")
    with pytest.raises(LoopError, match=r"loop.policies.cap_twist: .*pen-policy/policy.json: a policy of task 'pen_press'"):
        plan(_cfg(tmp_path, f"loop.policies={{cap_twist: {tmp_path / 'pen-policy'}}}"))
    meta = json.loads((tmp_path / "pen-policy" / "policy.json").read_text())
    (tmp_path / "pen-policy" / "policy.json").write_text(json.dumps({**meta, "version": 7, "task": "cap_twist"}))
    with pytest.raises(LoopError, match="format version 7 records no task or hand"):
        plan(_cfg(tmp_path, f"loop.policies={{cap_twist: {tmp_path / 'pen-policy'}}}"))
    # Roles asking a private cluster for more CPUs than it has would wait forever for a slot.
    from dextog_dist.loop.driver import run

    with pytest.raises(LoopError, match=r"ask for 2.25 CPUs .*loop.verifiers: 3 x 0.5.*loop.local_cpus = 2"):
        run(_cfg(tmp_path, "loop.verifiers.count=3", "loop.verifiers.num_cpus=0.5", "loop.learner.num_cpus=0.25", "loop.samplers.num_cpus=0.25",
                 "loop.policy_learner.num_cpus=0.25"), actors, progress=False)
    broken = broken_object(tmp_path / "src", "concave")
    assert main(["--config", "configs/debug.yaml", "--set", f"run_dir={tmp_path}", "--set",
                 f"loop.objects=[{broken}]"]) == 2  # an object that fails import validation
    with pytest.raises(ConfigError, match="loop.policies"):
        _cfg(tmp_path, "loop.policies=[1, 2]")
    assert not (tmp_path / "store").exists()  # nothing was started or written
