"""The driver of the closed loop: analytic synthesis -> rule filtering -> rounds of (learner fit,
sampler generation, verifier verification) -> the dataset export and a report.

Everything a round needs is in the store (``loop.store``), so ``--resume`` continues a run after
a crash: objects already synthesised are skipped, rule records are deduplicated by uid, pending
candidates are verified, and the learner continues from its checkpoint. Roles run as Ray actors
made by the factories the entry point hands in (``actors``: the library never imports them); weights move from the learner to the samplers through the object store
(``ray.put`` once per version). Bad input (unknown task, family, object that fails validation,
an out-of-range config value) fails here before any actor starts.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dextog_dist.config import Config
from dextog_dist.io import atomic_write_csv, atomic_write_text, tensorboard_writer
from dextog_dist.loop.ledger import Ledger
from dextog_dist.records import Columns as C


class LoopError(ValueError):
    """The loop cannot start: a bad config, task or object, or a run folder in the way."""


def plan(cfg: Config) -> list[tuple[object, str]]:
    """Validate the run and build its objects (into the asset cache, so actors only read them)."""
    from dextog_dist.objects.library import benchmark_set, resolve_object
    from dextog_dist.tasks import get_task

    for t in cfg.loop.tasks:
        if not get_task(t).task_oriented:
            raise LoopError(f"loop.tasks: {t!r} is task-agnostic; its grasps come from synthesis")
    from dextog_dist.errors import CheckpointError
    from dextog_dist.rl.ppo import check_policy

    from dextog_dist.loop.roles import starting_policy

    for t in cfg.loop.policies:
        get_task(t)  # an unknown task id fails here with the list of tasks
        if t not in cfg.loop.tasks:
            raise LoopError(f"loop.policies.{t}: {t!r} is not one of the run's loop.tasks {cfg.loop.tasks}")
    for t in cfg.loop.tasks if cfg.loop.verifier == "ppo" else ():
        folder = starting_policy(cfg, t)
        try:
            if folder is not None:
                check_policy(folder, t, cfg.hand.name)
        except CheckpointError as e:
            where = f"loop.policies.{t}" if t in cfg.loop.policies else f"the shipped policy of {t}"
            raise LoopError(f"{where}: {e}") from e
    entries = benchmark_set(tuple(cfg.loop.families), cfg.loop.per_family)
    out = []
    for e in entries:
        obj = resolve_object(f"{e.family}_{e.seed:03d}")
        obj.sdf_grids()
        out.append((obj, e.split))
    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.objects.validate import import_object

    for folder in cfg.loop.objects:  # a malformed folder fails here, naming the problem
        obj = ObjectModel.load(import_object(folder))
        if obj.id in {o.id for o, _ in out}:
            raise LoopError(f"loop.objects: {folder} has the id {obj.id!r} of another object of the run")
        obj.sdf_grids()
        out.append((obj, "seen"))
    return out


def _export(store_cols: dict, limit: int) -> dict:
    """Per object: up to ``limit`` task-oriented (verified first, then unverified rule and
    amplified, never failed ones) and up to ``limit`` task-agnostic grasps."""
    out = {}
    for oid, c in store_cols.items():
        to = np.flatnonzero((c[C.KIND] == C.KINDS[1]) & (c[C.SUCCESS] != 0))
        to = to[np.argsort(-c[C.SUCCESS][to], kind="stable")][:limit]
        ta = np.flatnonzero(c[C.KIND] == C.KINDS[0])[:limit]
        keep = np.concatenate([to, ta])
        if len(keep):
            out[oid] = {k: v[keep] for k, v in c.items() if k != C.UID}
    return out


@dataclass
class RunState:
    """What the stages of one run share: its inputs, the actors it started, its figures so far."""

    cfg: Config
    roles: object  # the actor factories (the entry point passes ``actors``)
    objects: list  # (ObjectModel, split)
    hand: object
    text_dim: int
    run_dir: Path
    run_name: str
    resume: bool = False
    progress: bool = True
    store: object = None
    started: list = field(default_factory=list)
    ledger: Ledger = field(default_factory=Ledger)
    log: list = field(default_factory=list)
    timing: dict = field(default_factory=dict)
    synth_counts: dict = field(default_factory=dict)
    rule_counts: dict = field(default_factory=dict)
    n_synth: int = 0
    published: dict = field(default_factory=dict)  # "weights", "policy/<task>" -> the object-store ref of the latest
    background: list = field(default_factory=list)  # refs of calls running beside the learner's fit
    arrived: dict = field(default_factory=dict)  # ref -> when the driver saw it done
    t0: float = field(default_factory=time.perf_counter)

    @property
    def by_id(self) -> dict:
        return {o.id: o for o, _ in self.objects}

    def timed(self, name: str, since: float) -> None:
        self.timing[name] = self.timing.get(name, 0.0) + time.perf_counter() - since

    def jobs(self) -> list[tuple[str, str]]:
        """(object id, task) of every task of the run on every object of its family."""
        from dextog_dist.tasks import TASKS

        return [(o.id, t) for o, _ in self.objects for t in self.cfg.loop.tasks if TASKS[t].family == o.family]


def run(cfg: Config, roles, resume: bool = False, progress: bool = True) -> dict:
    """Validate, start the roles as actors (``roles``: the actor factories, ``actors`` for Ray),
    run every stage, export; the actors are removed at the end (also on error), the store's
    segments stay for ``--resume``."""
    import ray

    from dextog_dist.hand.model import HandModel
    from dextog_dist.language.encoder import TextEncoder
    from dextog_dist.loop.raylocal import local_ray

    run_dir = Path(cfg.run_dir)
    if not resume and any((run_dir / "store" / "segments").glob("*.npz")):
        raise LoopError(f"{run_dir} already holds a run's store: pass --resume to continue it, or another run_dir")
    st = RunState(cfg=cfg, roles=roles, objects=plan(cfg), hand=HandModel.from_config(cfg.hand),
                  text_dim=TextEncoder.from_config(cfg.text).dim, run_dir=run_dir, run_name=run_id(cfg),
                  resume=resume, progress=progress)
    L = cfg.loop
    if L.ray_address == "local":
        # Every role of the rounds holds its CPUs at once: asking a private cluster for more
        # than it has would leave an actor unscheduled and the run waiting for it forever.
        asks = _round_roles(L)
        need = sum(r.count * r.num_cpus for r in asks.values())
        if need > L.local_cpus + 1e-9:
            raise LoopError(f"the rounds' roles ask for {need:g} CPUs (" + ", ".join(
                f"loop.{k}: {r.count} x {r.num_cpus:g}" for k, r in asks.items()) +
                f"), the local cluster has loop.local_cpus = {L.local_cpus}")
    with local_ray(L.local_cpus) if L.ray_address == "local" else _join(L.ray_address):
        try:
            if L.ray_address != "local":
                _wait_placeable(ray, _role_asks(L), L.placement_wait_s, st.progress)
            if resume:
                _remove_stale_actors(ray, st.run_name)
            st.store = roles.store_actor(cfg, run_dir / "store", st.run_name)
            st.started.append(st.store)
            synthesis_stage(st)
            rule_stage(st)
            rounds_stage(st)
            return export_stage(st)
        finally:
            for a in st.started:  # the run's actors go with it (a shared cluster outlives the run)
                ray.kill(a, no_restart=True)


def run_id(cfg: Config) -> str:
    """The actor-name prefix of a run: stable per run folder, so the fault tests can find them."""
    import hashlib

    return "dextog-" + hashlib.sha1(str(Path(cfg.run_dir).resolve()).encode()).hexdigest()[:8]


def synthesis_stage(st: RunState) -> None:
    """Analytic grasps of every object not synthesised yet, and task-guided seeds
    (``loop.guided_per_task``) of every (object, task) without rule records yet."""
    import ray
    from tqdm import tqdm

    from dextog_dist.tasks import TASKS

    t, L, store = time.perf_counter(), st.cfg.loop, st.store
    done = set(ray.get(store.query.remote(source="analytic")))
    todo = [(o.id, None, L.analytic_per_object) for o, _ in st.objects if o.id not in done]
    if L.guided_per_task:
        todo += [(o.id, t_id, L.guided_per_task) for o, _ in st.objects for t_id in L.tasks
                 if TASKS[t_id].family == o.family and not ray.get(store.query.remote(object_id=o.id, task=t_id,
                                                                                    source="rule"))]
    # Synthesis runs before any sampler or verifier exists, so it gets both roles' slots.
    st.n_synth = min(len(todo), L.samplers.count + L.verifiers.count)
    synths = st.roles.synthesiser_actors(st.cfg, st.run_name, st.n_synth) if todo else []
    st.started.extend(synths)
    _wait_started(ray, st.ledger, {"synthesiser": synths})
    futures = {}
    for i, (oid, t_id, n) in enumerate(todo):
        ref = synths[i % len(synths)].timed.remote("synthesize", oid, n, st.cfg.seed, t_id)
        st.ledger.submit(ref, "synthesiser", f"synthesiser-{i % len(synths)}", "synthesize")
        futures[ref] = (oid, t_id)
    for _ in tqdm(range(len(futures)), desc="analytic synthesis", unit="job", disable=not st.progress):
        ready, _ = ray.wait(list(futures), num_returns=1)
        oid, t_id = futures.pop(ready[0])
        cols, counts = st.ledger.done(ready[0], ray.get(ready[0]))
        st.synth_counts[oid if t_id is None else f"{oid}/{t_id} (guided)"] = counts
        if cols:
            ray.get(store.add.remote(oid, cols))
    for a in synths:  # free their memory for the next roles
        ray.kill(a, no_restart=True)
    st.started[:] = [x for x in st.started if all(x is not y for y in synths)]
    st.timed("synthesis", t)


def rule_stage(st: RunState) -> None:
    """Each task's rule over the analytic grasps of its family's objects -> rule records."""
    import ray

    from dextog_dist.stages import rule_filter
    from dextog_dist.tasks import TASKS

    t = time.perf_counter()
    by_id = st.by_id
    analytic = ray.get(st.store.query.remote(source="analytic"))
    for task_id in st.cfg.loop.tasks:
        for oid, cols in analytic.items():
            obj = by_id[oid]
            if obj.family != TASKS[task_id].family:
                continue
            cols = {k: v for k, v in cols.items() if k != C.UID}
            passed, sel = rule_filter(st.hand, obj, cols, task_id, st.cfg.rules, seed=st.cfg.seed)
            st.rule_counts[f"{oid}/{task_id}"] = [int(passed.sum()), len(passed)]
            if sel:
                ray.get(st.store.add.remote(oid, sel))
    st.timed("rules", t)


def rounds_stage(st: RunState) -> None:
    """``loop.rounds`` rounds of (the learners' fits, streamed generation and verification);
    rounds finished before a crash are not redone."""
    import ray
    from tqdm import tqdm

    cfg, L = st.cfg, st.cfg.loop
    learner = st.roles.learner_actor(cfg, st.text_dim, st.run_dir / "checkpoint", st.run_name)
    samplers = st.roles.sampler_actors(cfg, st.text_dim, st.run_name)
    verifiers = st.roles.verifier_actors(cfg, st.run_name)
    plearner = st.roles.policy_learner_actor(cfg, st.run_dir / "policies", st.run_name) if L.verifier == "ppo" else None
    roles = {"learner": [learner], "sampler": samplers, "verifier": verifiers}
    if plearner is not None:
        roles["policy_learner"] = [plearner]
    st.started.extend([a for group in roles.values() for a in group])
    _wait_started(ray, st.ledger, roles)
    state_path = st.run_dir / "loop_state.json"
    first, fitted = 0, None
    if st.resume and state_path.is_file():
        state = json.loads(state_path.read_text())
        first, st.log[:], fitted = int(state["rounds_done"]), state["log"], state.get("fitted")
    tb = tensorboard_writer(st.run_dir / "tensorboard")
    for r in tqdm(range(first, L.rounds), desc="rounds", unit="round", disable=not st.progress,
                  initial=first, total=L.rounds):
        # A round cut off after its fits continues from those fits' weights (the checkpoints hold
        # them): fitting again would train on a store the cut-off round had already added to.
        again = fitted if fitted and fitted.get("round") == r else None
        policy_refs = _submit_policy_fits(st, plearner, r) if plearner is not None else {}
        st.background[:] = list(policy_refs)
        row = {"round": r, **_fit(st, learner, r, again)}
        row.update(_publish_policies(st, policy_refs) if plearner is not None else {})
        atomic_write_text(state_path, json.dumps({"rounds_done": r, "log": st.log, "fitted": {"round": r, **row}},
                                                 indent=1) + "\n")
        t = time.perf_counter()
        row.update(_stream_round(st, samplers, verifiers, r))
        row.update(_diversity(ray.get(st.store.query.remote(kind="task_oriented")), st.hand))
        row["seconds"] = round(time.perf_counter() - st.t0, 1)
        st.timed("generate+verify", t)
        st.log.append(row)
        atomic_write_csv(st.run_dir / "loop_log.csv", st.log)
        atomic_write_text(state_path, json.dumps({"rounds_done": r + 1, "log": st.log}, indent=1) + "\n")
        if tb is not None:
            for k, v in row.items():
                if k != "round" and isinstance(v, (int, float)):
                    tb.add_scalar(f"loop/{k}", v, r)
            tb.flush()
    if tb is not None:
        tb.close()


def _fit(st: RunState, learner, r: int, done: dict | None = None) -> dict:
    """The learner's fit on every grasp not failed so far (in uid order: the same set trains the
    same way however its records arrived); its weights go to every sampler through the object
    store (one put per version). ``done``: the figures of this round's fit, already made before a
    crash: its weights are the learner's checkpoint, published without fitting again."""
    import ray

    from dextog_dist.records import take

    t = time.perf_counter()
    out = {}
    if done is not None and "version" in done:
        version, weights = ray.get(learner.current.remote())
        if version == done["version"]:
            return _publish(st, version, weights, {k: done[k] for k in ("version", "train_grasps", "loss")}, t)
    cols = ray.get(st.store.query.remote())
    train = {}
    for oid in sorted(cols):
        c = cols[oid]
        keep = np.flatnonzero(c[C.SUCCESS] != 0)
        if len(keep):
            train[oid] = take(c, keep[np.argsort(c[C.UID][keep], kind="stable")])
    if train:
        ref = learner.timed.remote("fit", train, st.cfg.loop.train_epochs, st.cfg.seed + r)
        st.ledger.submit(ref, "learner", "learner", "fit")
        _wait_for(st, ref)
        version, weights, stats = st.ledger.done(ref, ray.get(ref), now=st.arrived.pop(ref, None))
        out = {"version": version, "train_grasps": stats["grasps"], "loss": stats.get("loss", float("nan"))}
        return _publish(st, version, weights, out, t)
    st.timed("learner", t)
    return out


def _wait_for(st: RunState, ref) -> None:
    """Wait for ``ref``, noting when each call in ``st.background`` (the policy fits running
    beside it) arrives: the ledger then counts their wait for the driver as waiting, not as
    Ray's messaging."""
    import ray

    if ref in st.arrived:
        return
    pending = [ref, *(b for b in st.background if b not in st.arrived and b != ref)]
    while ref in pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for x in ready:
            st.arrived[x] = time.time()


def _publish(st: RunState, version: int, weights: dict, out: dict, t: float) -> dict:
    """The weights into the object store, one put per version: every generate call carries
    the ref, so a sampler Ray restarted takes them from its next call."""
    import ray

    tp = time.perf_counter()
    wref = ray.put((version, weights))
    st.ledger.put("weights", time.perf_counter() - tp, sum(v.numel() * v.element_size() for v in weights.values()))
    st.published["weights"] = wref
    st.timed("learner", t)
    return out


def _submit_policy_fits(st: RunState, plearner, r: int) -> dict:
    """One PPO fit per task (``loop.ppo_frames_per_round`` frames) on the task's task-oriented
    grasps in the store (in uid order), submitted to the policy learner so that they run while
    DexDiffu fits. The learner skips a task whose policy it saved for this round already (a
    resumed run)."""
    import ray

    from dextog_dist.records import take

    refs = {}
    for task in st.cfg.loop.tasks:
        cols = ray.get(st.store.query.remote(task=task, kind="task_oriented"))
        train = {}
        for oid, c in sorted(cols.items()):
            c = take(c, np.argsort(c[C.UID], kind="stable"))
            train[oid] = {k: v for k, v in c.items() if k != C.UID}
        if not train:
            continue
        ref = plearner.timed.remote("fit", task, train, st.cfg.loop.ppo_frames_per_round, r)
        st.ledger.submit(ref, "policy_learner", "policy_learner", "fit")
        refs[ref] = task
    return refs


def _publish_policies(st: RunState, refs: dict) -> dict:
    """Each fitted policy into the object store (one put per policy version; the verify calls
    carry it); -> the round's figures per task: PPO frames trained this round and the version
    the round verifies with."""
    import ray

    out = {}
    for ref, task in refs.items():
        _wait_for(st, ref)
        p = st.ledger.done(ref, ray.get(ref), now=st.arrived.pop(ref, None))
        tp = time.perf_counter()
        policy = {k: p[k] for k in ("version", "state", "obs_dim", "act_dim", "config")}
        wref = ray.put(policy)
        st.ledger.put("policy", time.perf_counter() - tp, sum(v.numel() * v.element_size() for v in p["state"].values()))
        # Every verify call of the task carries the ref (a verifier Ray restarted has no policy
        # until it gets one); the verifier loads a version once.
        st.published[f"policy/{task}"] = wref
        out[f"{task}.ppo_frames"] = p["trained"]
        out[f"{task}.policy_version"] = p["version"]
        if p["log"]:
            out[f"{task}.ppo_success_rate"] = p["log"][-1]["success_rate"]
    return out


def export_stage(st: RunState) -> dict:
    """The dataset (``loop.export_per_object`` per object and kind), report.json and report.md."""
    import ray

    from dextog_dist.dataset import write_dataset

    L = st.cfg.loop
    counts = ray.get(st.store.counts.remote())
    export = _export(ray.get(st.store.query.remote()), L.export_per_object)
    tasks = sorted({str(t) for c in export.values() for t in c[C.TASK]} | set(L.tasks))
    write_dataset(st.run_dir / "dataset", st.hand, st.objects, export, tasks, overwrite=True)
    wall = time.perf_counter() - st.t0
    n_actors = {"synthesiser": st.n_synth, "sampler": L.samplers.count, "verifier": L.verifiers.count, "learner": 1}
    verified = int(sum(r["verified"] for r in st.log))
    cpus = float(ray.cluster_resources().get("CPU", 0.0))
    report = {"objects": list(st.by_id), "synthesis": st.synth_counts, "rules": st.rule_counts, "rounds": st.log,
              "store": counts, "seconds": round(wall, 1),
              "role_seconds": {k: round(v, 1) for k, v in st.timing.items()},
              "ledger": st.ledger.summary(wall, n_actors), "cluster_cpus": cpus,
              # this invocation's verifications (a resumed run counts only its own rounds' work)
              "verified_per_hour_per_core": round(verified / (wall / 3600) / cpus, 2) if cpus else float("nan")}
    atomic_write_text(st.run_dir / "report.json", json.dumps(report, indent=1) + "\n")
    atomic_write_text(st.run_dir / "report.md", _markdown(report))
    return report


def _round_roles(L) -> dict:
    """The roles that hold their resources through the rounds: loop field -> RoleConfig."""
    roles = {"samplers": L.samplers, "verifiers": L.verifiers, "learner": L.learner}
    if L.verifier == "ppo":
        roles["policy_learner"] = L.policy_learner
    return roles


def _role_asks(L) -> dict[str, dict[str, float]]:
    """What one actor of each role (the store's too) asks of its node."""
    roles = {"store": L.store, **_round_roles(L)}
    return {k: {"CPU": r.num_cpus, "GPU": r.num_gpus, **r.resources} for k, r in roles.items()}


def unplaceable(asks: dict[str, dict[str, float]], nodes: list[dict[str, float]]) -> list[str]:
    """The roles whose actor no single node can hold (``nodes``: each alive node's total resources)."""
    fits = lambda ask, node: all(node.get(k, 0.0) + 1e-9 >= v for k, v in ask.items() if v > 0)  # noqa: E731
    return [role for role, ask in asks.items() if not any(fits(ask, n) for n in nodes)]


def _wait_placeable(ray, asks: dict, wait_s: float, progress: bool) -> None:
    """Wait (up to ``wait_s``) until every role's actor fits on some alive node: an actor no node
    can hold stays pending for ever, and the run with it."""
    deadline, said = time.time() + wait_s, False
    while True:
        nodes = [n["Resources"] for n in ray.nodes() if n.get("Alive")]
        bad = unplaceable(asks, nodes)
        if not bad:
            return
        if time.time() >= deadline:
            raise LoopError("no node of the cluster can hold " + "; ".join(
                f"loop.{r} (one actor asks {asks[r]})" for r in bad) + f" after {wait_s:g} s; the nodes offer " +
                "; ".join(str({k: v for k, v in n.items() if not k.startswith("node:")}) for n in nodes) +
                " (declare the resources with `ray start --resources` or in the cluster file)")
        if progress and not said:
            print(f"waiting up to {wait_s:g} s for nodes that can hold {bad}", flush=True)
            said = True
        time.sleep(1.0)


def _wait_started(ray, ledger, roles: dict[str, list]) -> None:
    """Wait until new actors answer (they start in parallel); each role's start-up is the time
    until the last of its actors answered."""
    t = time.perf_counter()
    refs = {h.ping.remote(): role for role, hs in roles.items() for h in hs}
    left = {role: len(hs) for role, hs in roles.items()}
    while refs:
        (ref,), _ = ray.wait(list(refs), num_returns=1)
        role = refs.pop(ref)
        ray.get(ref)
        left[role] -= 1
        if left[role] == 0:
            ledger.startup(role, time.perf_counter() - t)


def _diversity(cols_by_object: dict, hand) -> dict:
    """The paper's bootstrapping figures over the task-oriented grasps not failed so far: how
    many (valid), the mean normalised joint variance and the mean joint range."""
    import torch

    from dextog_dist.grasp.metrics import diversity

    q = [c[C.QPOS][c[C.SUCCESS] != 0] for c in cols_by_object.values()]
    q = np.concatenate(q) if q else np.zeros((0, hand.num_joints))
    d = diversity(torch.as_tensor(q, dtype=torch.float32), hand.joint_lower, hand.joint_upper)
    return {"valid": d["count"], "mean_variance": round(d["mean_variance"], 6), "mean_range": round(d["mean_range"], 4)}


def _remove_stale_actors(ray, run_name: str) -> None:
    """A driver killed mid-run leaves its named actors until Ray notices the job died; a
    resumed run takes the same names, so it removes any left over first."""
    from ray.util import list_named_actors

    for name in list_named_actors():
        if name.startswith(run_name + "/"):
            try:
                ray.kill(ray.get_actor(name), no_restart=True)
            except ValueError:  # gone meanwhile
                pass
    deadline = time.time() + 30
    while any(n.startswith(run_name + "/") for n in list_named_actors()) and time.time() < deadline:
        time.sleep(0.2)


def _stream_round(st: RunState, samplers, verifiers, r: int) -> dict:
    """One round's generation and verification as a stream: each sampler result is stored (and
    acknowledged) as it arrives and its new candidates go straight to the least busy verifier,
    so samplers and verifiers work at the same time. Candidates left unverified by a crashed
    run are verified first. Samplers wait while more than ``loop.max_pending`` candidates are
    out for verification (backpressure)."""
    import ray
    from tqdm import tqdm

    from dextog_dist.loop.store import record_uids
    from dextog_dist.records import take

    cfg, L, store, ledger = st.cfg, st.cfg.loop, st.store, st.ledger
    inflight: dict = {}  # ref -> ("sample", oid) | ("verify", (uids, task))
    out_for_verification = 0
    stats = {"sampled": 0, "rule_kept": 0, "capped": 0, "verified": 0, "succeeded": 0}

    def blank():
        return {"verified": 0, "succeeded": 0, "scripted_succeeded": 0, "share": 0.0, "scripted_share": 0.0}

    per_task = {t: blank() for t in L.tasks}

    def least_busy(pool, role):
        i = min(range(len(pool)), key=lambda k: ledger.in_flight(role, f"{role}-{k}"))
        return i, pool[i]

    def submit_verify(oid, task_id, sub, uids):
        i, v = least_busy(verifiers, "verifier")
        ref = v.timed.remote("verify", oid, task_id, sub, st.published.get(f"policy/{task_id}"))
        ledger.submit(ref, "verifier", f"verifier-{i}", "verify")
        inflight[ref] = ("verify", (uids, task_id), (oid, task_id, sub, uids))

    def submit_sample(oid, task_id, seed):
        i, s = least_busy(samplers, "sampler")
        ref = s.timed.remote("generate", oid, task_id, L.samples_per_task, seed, None, False,
                             st.published.get("weights"))
        ledger.submit(ref, "sampler", f"sampler-{i}", "generate")
        inflight[ref] = ("sample", oid, (oid, task_id, seed))

    def send_verify(oid, cols, uids):
        nonlocal out_for_verification
        for task_id in np.unique(cols[C.TASK]):
            m = cols[C.TASK] == task_id
            submit_verify(oid, str(task_id), {k: x[m] for k, x in cols.items() if k != C.UID}, uids[m])
            out_for_verification += int(m.sum())

    for oid, cols in ray.get(store.query.remote(kind="task_oriented", status=-1)).items():
        send_verify(oid, cols, cols[C.UID])
    queue = [(oid, task_id, cfg.seed + 1000 * r + i) for i, (oid, task_id) in enumerate(st.jobs())]
    bar = tqdm(total=len(queue), desc=f"round {r}", unit="job", disable=not st.progress, leave=False)
    while queue or inflight:
        while queue and out_for_verification <= L.max_pending:
            submit_sample(*queue.pop(0))
        (ref,), _ = ray.wait(list(inflight), num_returns=1)
        kind, info, call = inflight.pop(ref)
        try:
            value = ray.get(ref)
        except ray.exceptions.ActorUnavailableError:
            # The actor's node stopped answering and Ray has not yet declared it dead (and
            # restarted the actor): the call is sent again, to whichever actor is least busy.
            ledger.abandon(ref)
            time.sleep(0.5)
            (submit_sample if kind == "sample" else submit_verify)(*call)
            continue
        if kind == "sample":
            cols, got = ledger.done(ref, value)
            stats["sampled"] += got["sampled"]
            stats["rule_kept"] += got["kept"]
            if cols and L.verify_per_job and len(cols[C.TRANS]) > L.verify_per_job:
                # Only what verification can afford joins the store (the rest would wait
                # unverified, and a resumed run would verify it first).
                stats["capped"] += len(cols[C.TRANS]) - L.verify_per_job
                cols = take(cols, slice(0, L.verify_per_job))
            if cols:
                new = ray.get(store.insert.remote(info, cols))  # acknowledged: durable from here on
                if len(new):
                    uids = record_uids(info, cols)  # the store's own key, computed the same way here
                    sel = np.isin(uids, new)
                    send_verify(info, take(cols, sel), uids[sel])
            bar.update(1)
        else:
            uids, task_id = info
            res = ledger.done(ref, value)
            ok = res[C.SUCCESS]
            ray.get(store.set_success.remote(uids, ok, verdict={k: res[k] for k in C.VERDICT}))
            out_for_verification -= len(ok)
            stats["verified"] += len(ok)
            stats["succeeded"] += int(ok.sum())
            t = per_task.setdefault(task_id, blank())
            t["verified"] += len(ok)
            t["succeeded"] += int(ok.sum())
            t["share"] += float(res[C.SHARE].sum())
            scripted = res["scripted_share"]
            if not np.isnan(scripted).any():
                t["scripted_succeeded"] += int((scripted >= cfg.verify.threshold).sum())
                t["scripted_share"] += float(scripted.sum())
            else:
                t["scripted_share"] = float("nan")
        busy = {c: ledger.in_flight(actor=c) for c in [f"sampler-{k}" for k in range(len(samplers))]
                + [f"verifier-{k}" for k in range(len(verifiers))]}
        bar.set_postfix(verified=stats["verified"], ok=stats["succeeded"],
                        queued=",".join(f"{k.split('-')[0][0]}{k.split('-')[1]}:{v}" for k, v in busy.items()))
    bar.close()
    for task_id, t in per_task.items():  # flat, for the CSV log and the report
        n = t["verified"]
        stats[f"{task_id}.verified"] = n
        stats[f"{task_id}.succeeded"] = t["succeeded"]
        stats[f"{task_id}.scripted_succeeded"] = t["scripted_succeeded"] if not np.isnan(t["scripted_share"]) else -1
        stats[f"{task_id}.mean_share"] = round(t["share"] / n, 4) if n else float("nan")
        stats[f"{task_id}.mean_scripted_share"] = round(t["scripted_share"] / n, 4) if n else float("nan")
    return stats


def _join(address: str):
    from contextlib import contextmanager

    @contextmanager
    def ctx():
        import ray

        ray.init(address=address)
        try:
            yield ray
        finally:
            ray.shutdown()

    return ctx()


def _markdown(rep: dict) -> str:
    lines = ["# DexTOG loop report", "", f"{len(rep['objects'])} objects, {rep['seconds']} s in all.", "",
             "## Records by source and task", "", "| source | task | records |", "|---|---|---|"]
    for src, per in sorted(rep["store"]["by_source"].items()):
        for task, n in sorted(per.items()):
            lines.append(f"| {src} | {task} | {n} |")
    for q in rep["store"].get("quarantined", []):
        lines += ["", f"**A store segment was unreadable and set aside** (its records are lost): {q['file']} ({q['error']})"]
    lines += ["", "## Verified successes per task", "", "| task | successes |", "|---|---|"]
    for task, n in sorted(rep["store"]["verified_success"].items()):
        lines.append(f"| {task} | {n} |")
    lines += ["", "## Rounds", "", "| round | train grasps | sampled | rule kept | verified | succeeded | s |",
              "|---|---|---|---|---|---|---|"]
    for r in rep["rounds"]:
        lines.append(f"| {r['round']} | {r.get('train_grasps', 0)} | {r['sampled']} | {r['rule_kept']} | "
                     f"{r['verified']} | {r['succeeded']} | {r['seconds']} |")
    tasks = sorted({k.split(".")[0] for r in rep["rounds"] for k in r if k.endswith(".verified")})
    if tasks:
        lines += ["", "## Verification per round and task", "",
                  "Each candidate's verdict is its success share over the same labelling starts (seeded object "
                  "placements and jittered hand starts) for both controllers; the label is the first column's. "
                  "Policy version = PPO frames the task's policy had trained on (-1: the scripted controller labels).",
                  "", "| round | task | PPO frames this round | policy version | verified | successes (label) | "
                  "scripted successes | mean share | mean scripted share |", "|---|---|---|---|---|---|---|---|---|"]
        for r in rep["rounds"]:
            for t in tasks:
                g = lambda k, d="": r.get(f"{t}.{k}", d)  # noqa: E731
                scripted = g("scripted_succeeded", -1)
                lines.append(f"| {r['round']} | {t} | {g('ppo_frames', 0)} | {g('policy_version', -1)} | "
                             f"{g('verified', 0)} | {g('succeeded', 0)} | {scripted if scripted >= 0 else 'not run'} | "
                             f"{g('mean_share')} | {g('mean_scripted_share')} |")
    lines += ["", "## Time per stage (s)", ""] + [f"- {k}: {v}" for k, v in rep["role_seconds"].items()]
    led = rep.get("ledger")
    if led:
        lines += ["", "## Where the time went (actor calls)", "",
                  "| role | actors | start-up s | calls | work s | busy share | dispatch s | return s |",
                  "|---|---|---|---|---|---|---|---|"]
        for role, v in sorted(led["roles"].items()):
            lines.append(f"| {role} | {v['actors']} | {v.get('startup_s', 0.0):.1f} | {v['calls']} | {v['work_s']:.1f} | "
                         f"{v['busy_share']:.2f} | {v['dispatch_s']:.2f} | {v['return_s']:.2f} |")
        lines += ["", (f"Ray overhead (messaging + weight puts) / work: {led['overhead_share']:.4f} "
                  f"({led['messaging_s']:.2f} s + {led['put_s']:.3f} s against {led['work_s']:.1f} s of work; "
                  f"{led['put_bytes'] / 1e6:.1f} MB of weights put). Verified grasps per hour per core: "
                  f"{rep['verified_per_hour_per_core']} ({rep['cluster_cpus']:g} CPUs).")]
    return "\n".join(lines) + "\n"
