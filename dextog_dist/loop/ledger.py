"""Where the loop's time goes: a ledger of every actor call, split into work and Ray overhead.

Each actor call goes through ``timed`` (``actors``), which returns the method's result with the
wall-clock start and end of the work inside the actor. With the driver's own submit and receive
times that splits a call's round trip into
* dispatch: from ``max(submit, the end of the actor's previous call)`` to the start of the work
  (messaging, argument deserialisation, actor scheduling; queueing behind the actor's previous
  call is not overhead and is excluded),
* work: inside the method,
* return: from the end of the work to the driver holding the result (result serialisation,
  messaging, the driver's own lag in collecting it).
Clocks: the actor's ``time.time()`` against the driver's; one machine shares a clock, across
nodes NTP skew of a few ms would show up in dispatch/return (each is clamped at 0).
Where: ``timed`` also returns the Ray node id the call ran on; the summary lists per role the
nodes its calls ran on (with the actors, first start and last end there), so a placement by
resources and an actor restarted on another node after a node failure both show in the report.

Busy share of a role = its actors' summed work / (actors x the loop's wall time): the share of
the role's reserved slots doing work. Pure bookkeeping, no Ray import: tested directly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field


@dataclass
class Call:
    role: str
    actor: str
    method: str
    submit: float
    start: float = float("nan")
    end: float = float("nan")
    received: float = float("nan")
    node: str = ""  # the Ray node id the work ran on ("" where the actor did not say)


@dataclass
class Ledger:
    calls: list[Call] = field(default_factory=list)
    puts: list[tuple[str, float, int]] = field(default_factory=list)  # (what, seconds, bytes)
    startups: dict[str, float] = field(default_factory=dict)  # role -> seconds until its actors answered
    resent: dict[str, int] = field(default_factory=dict)  # role -> calls sent again (actor unreachable)
    _open: dict = field(default_factory=dict)
    # Open calls per (role, actor): the driver asks for every actor's count on every event, so a
    # scan of the open calls (O(calls) per question) made its bookkeeping quadratic in the actors.
    _counts: dict = field(default_factory=dict)

    def submit(self, key, role: str, actor: str, method: str, now: float | None = None) -> None:
        """Record a call just submitted; ``key`` is what ``done`` will be given (the ObjectRef)."""
        self._open[key] = Call(role, actor, method, time.time() if now is None else now)
        for k in ((None, None), (role, None), (None, actor), (role, actor)):
            self._counts[k] = self._counts.get(k, 0) + 1

    def done(self, key, value, now: float | None = None):
        """Close the call of ``key`` with the actor's (result, start, end[, node id]); returns the
        result."""
        out, start, end, *node = value
        c = self._close(key)
        c.start, c.end, c.received = float(start), float(end), time.time() if now is None else now
        c.node = str(node[0]) if node else ""
        self.calls.append(c)
        return out

    def abandon(self, key) -> None:
        """Drop the open call of ``key`` (its actor was unreachable; the driver sends it again)."""
        c = self._close(key)
        self.resent[c.role] = self.resent.get(c.role, 0) + 1

    def _close(self, key) -> Call:
        c = self._open.pop(key)
        for k in ((None, None), (c.role, None), (None, c.actor), (c.role, c.actor)):
            self._counts[k] -= 1
        return c

    def startup(self, role: str, seconds: float) -> None:
        """Actor start-up (process, imports, models) is neither work nor messaging: kept apart."""
        self.startups[role] = self.startups.get(role, 0.0) + float(seconds)

    def put(self, what: str, seconds: float, nbytes: int) -> None:
        self.puts.append((what, float(seconds), int(nbytes)))

    def in_flight(self, role: str | None = None, actor: str | None = None) -> int:
        return self._counts.get((role, actor), 0)

    def summary(self, wall_s: float, actors_per_role: dict[str, int]) -> dict:
        """Per role: calls, work_s, busy_share, dispatch_s, return_s; overall Ray overhead."""
        roles: dict[str, dict] = {}
        prev_end: dict[str, float] = {}
        for c in sorted(self.calls, key=lambda c: c.start):
            r = roles.setdefault(c.role, {"calls": 0, "work_s": 0.0, "dispatch_s": 0.0, "return_s": 0.0})
            ready = max(c.submit, prev_end.get(c.actor, c.submit))
            r["calls"] += 1
            r["work_s"] += max(0.0, c.end - c.start)
            r["dispatch_s"] += max(0.0, c.start - ready)
            r["return_s"] += max(0.0, c.received - c.end)
            prev_end[c.actor] = c.end
            if c.node:
                n = r.setdefault("nodes", {}).setdefault(c.node, {"calls": 0, "actors": [], "first_start": c.start,
                                                                   "last_end": c.end})
                n["calls"] += 1
                n["last_end"] = max(n["last_end"], c.end)
                if c.actor not in n["actors"]:
                    n["actors"].append(c.actor)
        for name, r in roles.items():
            n = max(1, actors_per_role.get(name, 1))
            r["busy_share"] = r["work_s"] / (n * wall_s) if wall_s > 0 else float("nan")
            r["actors"] = n
            for k in ("work_s", "dispatch_s", "return_s", "busy_share"):
                r[k] = round(r[k], 4)
        work = sum(r["work_s"] for r in roles.values())
        msg = sum(r["dispatch_s"] + r["return_s"] for r in roles.values())
        put_s = sum(p[1] for p in self.puts)
        def row(name):  # a role's row, also for roles with no finished call
            return roles.setdefault(name, {"calls": 0, "work_s": 0.0, "dispatch_s": 0.0, "return_s": 0.0,
                                           "busy_share": 0.0, "actors": actors_per_role.get(name, 1)})

        for name, n in self.resent.items():
            row(name)["resent"] = n
        for name, secs in self.startups.items():
            row(name)["startup_s"] = round(secs, 3)
        return {"roles": roles, "work_s": round(work, 3), "messaging_s": round(msg, 3), "put_s": round(put_s, 4),
                "put_bytes": sum(p[2] for p in self.puts),
                "overhead_share": round((msg + put_s) / work, 4) if work > 0 else float("nan")}
