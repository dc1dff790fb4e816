"""The loop beyond this machine, by simulation: where the driver, the store or the object store
becomes the limit as actors grow (1, 10, 100, 1000 verifiers, samplers in proportion).

Measured here, in-process: the real store (``loop.store.GraspStore``) filled to 1M synthetic
records (add, verdict, the training query, replay), and the driver's per-event bookkeeping with
the real ``Ledger`` at each actor count (the least-busy choice and the progress line scan every
actor, as ``driver._stream_round`` does). Taken from a main-job run's ``report.json``: the work per
sampler and verifier call and Ray's messaging per call. Assumed (stated in the output): the
network bandwidth the weights cross once per sampler and version.

The simulation streams generation and verification as ``_stream_round`` does: each sampler always
has a call out (up to ``--max-pending`` candidates awaiting verification); the driver is one server
that handles each result in turn (bookkeeping, messaging, and the store call it waits for); verify
calls go to free verifiers. The learner's fit between rounds is left out (the round barrier is
its own issue). Prints the throughput curve and saves it to bench/results/scale.json.

    python bench/bench_scale.py [--report runs/local/report.json] [--records 1000000]
"""

from __future__ import annotations

import argparse
import heapq
import json
import pickle
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import Results  # noqa: E402

from dextog_dist.loop.ledger import Ledger  # noqa: E402
from dextog_dist.loop.store import GraspStore, record_uids  # noqa: E402
from dextog_dist.records import Columns as C  # noqa: E402

TASKS = ("stapler_click", "spray_press", "spray_trigger", "cap_twist", "pen_press")


def synthetic(n: int, task: str, rng, joints: int = 22) -> dict:
    """n task-oriented candidates in the store's columns (random poses: only sizes matter)."""
    f = np.float32
    return {C.TRANS: rng.normal(size=(n, 3)).astype(f), C.ROT: np.tile(np.eye(3, dtype=f), (n, 1, 1)),
            C.QPOS: rng.uniform(size=(n, joints)).astype(f), C.OBJECT_QPOS: np.zeros((n, 1), f),
            C.Q1: rng.uniform(size=n).astype(f), C.PEN_CM: np.zeros(n, f), C.TASK: np.full(n, task),
            C.TEXT: np.full(n, "press the button"), C.KIND: np.full(n, "task_oriented"),
            C.SOURCE: np.full(n, "amplified"), C.SUCCESS: np.full(n, -1, np.int8)}


def _t(fn, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def store_figures(total: int, objects: int, batch: int, call: int, rng) -> dict:
    """Fill a real store to ``total`` records in ``batch``-record adds over ``objects`` objects;
    at each decade: the time of one driver-sized insert (``call`` records) and its verdicts, the
    training query (every column of every record) and a pending query; at the end the replay."""
    root = Path(tempfile.mkdtemp(prefix="scale-store-"))
    out = {"sizes": [], "insert_s": [], "set_success_s": [], "query_all_s": [], "query_pending_s": [],
           "query_all_mb": []}
    try:
        store = GraspStore(root)
        checkpoints = sorted({10 ** k for k in range(3, 7) if 10 ** k <= total} | {total})
        filled, i, t_fill = 0, 0, time.perf_counter()
        for size in checkpoints:
            while filled < size:
                n = min(batch, size - filled)
                store.add(f"obj_{i % objects:04d}", synthetic(n, TASKS[i % len(TASKS)], rng))
                filled, i = filled + n, i + 1
            probe = synthetic(call, TASKS[0], rng)
            oid = f"obj_{i % objects:04d}"
            t_ins = _t(lambda: store.insert(oid, probe), 1)  # later repeats would be duplicates (no-ops)
            uids = record_uids(oid, probe)
            t_set = _t(lambda: store.set_success(uids, np.ones(call, np.int8)))
            t_all = _t(lambda: store.query(), 1)
            t_pend = _t(lambda: store.query(kind="task_oriented", status=-1), 1)
            mb = sum(v.nbytes for c in store.query().values() for v in c.values()) / 1e6
            for k, v in (("sizes", len(store)), ("insert_s", t_ins), ("set_success_s", t_set),
                         ("query_all_s", t_all), ("query_pending_s", t_pend), ("query_all_mb", mb)):
                out[k].append(v)
            print(f"  store {len(store):>8} records: insert {call} {1e3 * t_ins:7.1f} ms, verdicts "
                  f"{1e3 * t_set:6.1f} ms, training query {t_all:6.2f} s ({mb:.0f} MB), pending query "
                  f"{t_pend:5.2f} s", flush=True)
        out["fill_s"] = time.perf_counter() - t_fill
        out["fill_records_per_s"] = filled / out["fill_s"]
        t = time.perf_counter()
        n = len(GraspStore(root))
        out["replay_s"] = time.perf_counter() - t
        out["segments"] = len(list((root / "segments").glob("*.npz")))
        out["disk_mb"] = sum(p.stat().st_size for p in (root / "segments").glob("*.npz")) / 1e6
        assert n == len(store)
        print(f"  filled at {out['fill_records_per_s']:.0f} records/s; replay of {n} records from "
              f"{out['segments']} segments ({out['disk_mb']:.0f} MB): {out['replay_s']:.1f} s")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return out


def driver_event_s(samplers: int, verifiers: int, call: int, rng) -> float:
    """Driver CPU per handled result at this actor count, with one call out per actor: the
    ledger's submit and done, the least-busy choice over a role's actors and the progress line
    over every actor (the loops of ``driver._stream_round``), and unpickling the result."""
    led = Ledger()
    pools = {"sampler": samplers, "verifier": verifiers}
    for role, n in pools.items():
        for k in range(n):
            led.submit((role, k), role, f"{role}-{k}", "x", now=0.0)
    result = pickle.dumps(synthetic(call, TASKS[0], rng))
    names = [f"{r}-{k}" for r, n in pools.items() for k in range(n)]

    def event():
        led.done(("verifier", 0), (pickle.loads(result), 0.0, 0.0, "n"), now=0.0)
        min(range(verifiers), key=lambda k: led.in_flight("verifier", f"verifier-{k}"))
        led.submit(("verifier", 0), "verifier", "verifier-0", "x", now=0.0)
        {c: led.in_flight(actor=c) for c in names}

    reps = max(3, 2000 // max(1, samplers + verifiers))
    return _t(lambda: [event() for _ in range(reps)]) / reps


def simulate(samplers: int, verifiers: int, costs: dict, horizon_s: float, rng) -> dict:
    """Discrete-event run of the streamed rounds: -> verified/s and each resource's busy share."""
    per_call, cand, max_pending = costs["sampler_s"], costs["candidates"], costs["max_pending"]
    drv = costs["driver_s"] + costs["messaging_s"]
    ev = []  # (time, seq, kind, actor)
    seq = 0

    def push(t, kind, a):
        nonlocal seq
        heapq.heappush(ev, (t, seq, kind, a))
        seq += 1

    def work(mean):  # service times vary call to call (exponential around the measured mean)
        return rng.exponential(mean)

    pending, verify_q, free_v = 0, [], list(range(verifiers))
    waiting_samplers = []
    driver_free, driver_busy, store_busy, verified = 0.0, 0.0, 0.0, 0
    for s in range(samplers):
        push(work(per_call), "sample", s)
    while ev:
        t, _, kind, a = heapq.heappop(ev)
        if t > horizon_s:
            break
        start = max(t, driver_free)  # results wait for the driver, one at a time
        store = costs["insert_s"] if kind == "sample" else costs["set_success_s"]
        driver_free = start + drv + store
        driver_busy += drv + store
        store_busy += store
        if kind == "sample":
            pending += cand
            verify_q.append(cand)
            if pending <= max_pending:
                push(driver_free + work(per_call), "sample", a)
            else:
                waiting_samplers.append(a)
        else:
            verified += a[1]
            pending -= a[1]
            free_v.append(a[0])
            while waiting_samplers and pending <= max_pending:
                push(driver_free + work(per_call), "sample", waiting_samplers.pop())
        while verify_q and free_v:
            n = verify_q.pop(0)
            push(driver_free + work(n * costs["verify_per_candidate_s"]), "verify", (free_v.pop(), n))
    return {"verified_per_s": verified / horizon_s, "driver_busy": min(1.0, driver_busy / horizon_s),
            "store_busy": min(1.0, store_busy / horizon_s)}


def measured_costs(report: Path | None) -> dict:
    """Per-call work and messaging of a main-job run (its report.json), else the 2026-12-22
    main-job figures (local.yaml, 2 cores: sampler 5.0 s per call of 32 samples, 8 kept; verifier
    1.30 s per candidate; 3.6 ms of Ray messaging per call)."""
    if report is None or not report.is_file():
        return {"sampler_s": 4.98, "verify_per_candidate_s": 1.30, "candidates": 8, "messaging_s": 0.0036,
                "weights_mb": 15.6, "source": "2026-12-22 main-job figures (docs/experiments)"}
    rep = json.loads(report.read_text())
    roles = rep["ledger"]["roles"]
    s, v = roles["sampler"], roles["verifier"]
    verified = sum(r["verified"] for r in rep["rounds"])
    calls = sum(r["calls"] for r in roles.values())
    msg = sum(r["dispatch_s"] + r["return_s"] for r in roles.values()) / max(1, calls)
    versions = max(1, roles.get("learner", {}).get("calls", 1))
    return {"sampler_s": s["work_s"] / s["calls"], "verify_per_candidate_s": v["work_s"] / max(1, verified),
            "candidates": max(1, round(verified / max(1, s["calls"]))), "messaging_s": msg,
            "weights_mb": rep["ledger"]["put_bytes"] / versions / 1e6, "source": str(report)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", type=Path, default=Path("runs/local/report.json"),
                    help="a main-job report.json for the per-call costs (default figures if absent)")
    ap.add_argument("--records", type=int, default=1_000_000, help="synthetic records the store is filled to")
    ap.add_argument("--objects", type=int, default=80, help="objects the records spread over (cluster.yaml: 80)")
    ap.add_argument("--actors", type=int, nargs="+", default=[1, 10, 100, 1000], help="verifier counts")
    ap.add_argument("--max-pending", type=int, default=8192, help="loop.max_pending (cluster.yaml: 8192)")
    ap.add_argument("--horizon", type=float, default=600.0, help="simulated seconds per actor count")
    ap.add_argument("--bandwidth-gbs", type=float, default=1.25,
                    help="assumed bytes/s (GB) the head's object store sends weights at (10 Gb/s NIC)")
    args = ap.parse_args()
    if args.records < 1000 or args.objects < 1 or min(args.actors) < 1 or args.horizon <= 0:
        ap.error("--records >= 1000, --objects >= 1, --actors >= 1 and --horizon > 0")
    rng = np.random.default_rng(0)
    costs = measured_costs(args.report)
    costs["max_pending"] = args.max_pending
    print(f"per-call costs from {costs['source']}: sampler {costs['sampler_s']:.2f} s/call, "
          f"{costs['candidates']} candidates/call, verifier {costs['verify_per_candidate_s']:.2f} s/candidate, "
          f"Ray messaging {1e3 * costs['messaging_s']:.1f} ms/call, weights {costs['weights_mb']:.1f} MB/version")
    print(f"store: filling to {args.records} synthetic records over {args.objects} objects")
    st = store_figures(args.records, args.objects, 10_000, costs["candidates"], rng)
    # Samplers per verifier so that sampling keeps the verifiers fed (measured work per call).
    # (A quarter more than the mean needs: call times vary, and a starved verifier is wasted.)
    ratio = 1.25 * costs["sampler_s"] / (costs["candidates"] * costs["verify_per_candidate_s"])
    res = Results("scale")
    store_rows = Results("scale")
    for k, key in (("insert", "insert_s"), ("verdicts", "set_success_s")):
        store_rows.add(f"store {k} of {costs['candidates']} records at {st['sizes'][-1]} records", 1e3 * st[key][-1], "ms")
    store_rows.add(f"store training query at {st['sizes'][-1]} records", st["query_all_s"][-1], "s")
    store_rows.add(f"store training query size at {st['sizes'][-1]} records", st["query_all_mb"][-1], "MB")
    store_rows.add(f"store pending query at {st['sizes'][-1]} records", st["query_pending_s"][-1], "s")
    store_rows.add("store add throughput (10k-record adds)", st["fill_records_per_s"], "records/s")
    store_rows.add(f"store replay of {st['sizes'][-1]} records", st["replay_s"], "s")
    curve = []
    print(f"{'verifiers':>9} {'samplers':>8} {'driver ms/event':>15} {'verified/s':>10} {'driver busy':>11} "
          f"{'store busy':>10} {'weights s/version':>17}  limit")
    for n_v in args.actors:
        n_s = max(1, round(n_v * ratio))
        drv = driver_event_s(n_s, n_v, costs["candidates"], rng)
        # The store call the driver waits for, at the store's size after an hour at this rate.
        c = {**costs, "driver_s": drv, "insert_s": st["insert_s"][-1], "set_success_s": st["set_success_s"][-1]}
        sim = simulate(n_s, n_v, c, args.horizon, rng)
        # The same without backpressure: what the driver alone allows.
        free = simulate(n_s, n_v, {**c, "max_pending": 10 ** 12}, args.horizon, rng)
        ideal = n_v / (costs["verify_per_candidate_s"])  # verifiers never waiting
        weights_s = n_s * costs["weights_mb"] / 1e3 / args.bandwidth_gbs
        bound = n_v * costs["candidates"] > args.max_pending  # fewer candidates out than verifiers could take
        limit = ("driver" if sim["driver_busy"] > 0.9 else
                 f"backpressure (max_pending {args.max_pending})" if bound and sim["verified_per_s"] < 0.8 * ideal
                 else "verifiers (work-bound)" if sim["verified_per_s"] > 0.8 * ideal else "sampling")
        sim["unbounded_verified_per_s"], sim["unbounded_driver_busy"] = free["verified_per_s"], free["driver_busy"]
        if weights_s > 60:
            limit += "; object store (weights)"
        row = {"verifiers": n_v, "samplers": n_s, "driver_ms_per_event": 1e3 * drv, **sim,
               "ideal_verified_per_s": ideal, "weights_s_per_version": weights_s, "limit": limit}
        curve.append(row)
        print(f"{n_v:>9} {n_s:>8} {1e3 * drv:>15.3f} {sim['verified_per_s']:>10.2f} {sim['driver_busy']:>11.2f} "
              f"{sim['store_busy']:>10.2f} {weights_s:>17.2f}  {limit}; without backpressure "
              f"{free['verified_per_s']:.1f}/s, driver busy {free['driver_busy']:.2f}")
        res.add(f"simulated verified grasps/s, {n_v} verifiers + {n_s} samplers", sim["verified_per_s"], "grasps/s")
        res.add(f"driver busy share, {n_v} verifiers", sim["driver_busy"], "share")
        res.add(f"driver ms per result, {n_v + n_s} actors", 1e3 * drv, "ms")
    # When does the driver saturate: events/s it can handle against the events/s the actors make.
    top = curve[-1]
    per_event = top["driver_ms_per_event"] / 1e3 + costs["messaging_s"] + st["set_success_s"][-1]
    cap = 1 / per_event * costs["candidates"] / 2  # two events (sample, verify) per call of candidates
    print(f"driver ceiling at {top['verifiers']} verifiers: ~{cap:.0f} verified grasps/s "
          f"({1e3 * per_event:.2f} ms per event: bookkeeping, Ray messaging, the store call it waits for)")
    # The headline (the README's figures table shows a file's first row) goes first.
    res.rows.insert(0, {"figure": "simulated driver ceiling (verified)", "value": float(cap),
                        "unit": "grasps/s", "target": ""})
    res.rows += store_rows.rows
    res.save()
    extra = Path(__file__).parent / "results" / "scale.json"
    doc = json.loads(extra.read_text())
    doc.update({"costs": costs, "store": st, "curve": curve})
    extra.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
