"""The call ledger: work, dispatch and return split on constructed timelines."""

from __future__ import annotations

import pytest

from dextog_dist.loop.ledger import Ledger


def test_ledger_splits_round_trips_and_excludes_queueing():
    led = Ledger()
    # sampler-0 gets two calls at t=0: the second queues behind the first (not overhead).
    led.submit("a", "sampler", "sampler-0", "generate", now=0.0)
    led.submit("b", "sampler", "sampler-0", "generate", now=0.0)
    led.submit("c", "verifier", "verifier-0", "verify", now=1.0)
    assert led.in_flight("sampler") == 2 and led.in_flight(actor="verifier-0") == 1
    assert led.done("a", ("A", 0.1, 2.1), now=2.3) == "A"  # 0.1 s dispatch, 2 s work, 0.2 s return
    assert led.done("b", ("B", 2.15, 4.15), now=4.25) == "B"  # ready at 2.1: 0.05 s dispatch
    assert led.done("c", ("C", 1.5, 2.5), now=2.5) == "C"
    assert led.in_flight() == 0
    led.put("weights", 0.25, 1000)
    s = led.summary(wall_s=5.0, actors_per_role={"sampler": 1, "verifier": 2})
    smp, ver = s["roles"]["sampler"], s["roles"]["verifier"]
    assert smp["calls"] == 2 and smp["work_s"] == pytest.approx(4.0)
    assert smp["dispatch_s"] == pytest.approx(0.15) and smp["return_s"] == pytest.approx(0.3)
    assert smp["busy_share"] == pytest.approx(4.0 / 5.0)
    assert ver["busy_share"] == pytest.approx(1.0 / (2 * 5.0))  # two reserved verifiers, one worked
    assert ver["dispatch_s"] == pytest.approx(0.5) and ver["return_s"] == 0.0
    assert s["messaging_s"] == pytest.approx(0.95) and s["put_bytes"] == 1000
    assert s["overhead_share"] == pytest.approx((0.95 + 0.25) / 5.0)


def test_ledger_clamps_clock_skew():
    led = Ledger()
    led.submit(1, "learner", "learner", "fit", now=10.0)
    led.done(1, (None, 9.9, 12.0), now=11.9)  # an actor clock a little behind the driver's
    r = led.summary(3.0, {})["roles"]["learner"]
    assert r["dispatch_s"] == 0.0 and r["return_s"] == 0.0 and r["work_s"] == pytest.approx(2.1)


def test_ledger_says_where_each_call_ran():
    led = Ledger()
    led.submit("a", "verifier", "verifier-0", "verify", now=0.0)
    led.submit("b", "verifier", "verifier-0", "verify", now=0.0)
    led.done("a", ("A", 0.1, 1.0, "node-1"), now=1.0)
    assert led.done("b", ("B", 5.0, 6.0, "node-2"), now=6.0) == "B"  # restarted on another node
    nodes = led.summary(6.0, {})["roles"]["verifier"]["nodes"]
    assert nodes == {"node-1": {"calls": 1, "actors": ["verifier-0"], "first_start": 0.1, "last_end": 1.0},
                     "node-2": {"calls": 1, "actors": ["verifier-0"], "first_start": 5.0, "last_end": 6.0}}


def test_an_abandoned_call_frees_its_actor_and_is_counted():
    led = Ledger()
    led.submit("a", "verifier", "verifier-0", "verify", now=0.0)
    led.abandon("a")  # its actor was unreachable: sent again as "b"
    assert led.in_flight("verifier") == 0 and led.in_flight(actor="verifier-0") == 0
    led.submit("b", "verifier", "verifier-1", "verify", now=1.0)
    led.done("b", ("B", 1.0, 2.0), now=2.0)
    v = led.summary(wall_s=2.0, actors_per_role={"verifier": 2})["roles"]["verifier"]
    assert v["calls"] == 1 and v["resent"] == 1 and v["work_s"] == pytest.approx(1.0)
