"""One round of the loop in this process, over the same roles the Ray driver runs as actors:
the learner's fit, its weights to the sampler, the sampler's generation. Amplification
(``loop.amplify``) is rounds of it with no verifier; the Ray driver streams the same role calls
through actors (``driver.rounds_stage``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Job:
    """One sampler call: n grasps of ``task`` on ``object_id`` for ``text`` (None: drawn by seed)."""

    object_id: str
    task: str
    n: int
    seed: int
    text: str | None = None


def local_round(learner, sampler, train: dict[str, dict], jobs: list[Job], epochs: int, seed: int,
                measure_q1: bool = False) -> tuple[dict, dict[str, list[dict]]]:
    """Fit ``learner`` on ``train`` (columns per object) for ``epochs``, hand its weights to
    ``sampler`` and run ``jobs``. Returns the round's figures {version, train_grasps, loss,
    sampled, rule_kept} and the kept columns of each job, per object."""
    version, weights, stats = learner.fit(train, epochs, seed)
    sampler.set_weights((version, weights))
    row = {"version": version, "train_grasps": stats["grasps"], "loss": stats.get("loss", float("nan")),
           "sampled": 0, "rule_kept": 0}
    found: dict[str, list[dict]] = {}
    for job in jobs:
        cols, st = sampler.generate(job.object_id, job.task, job.n, seed=job.seed, text=job.text,
                                    measure_q1=measure_q1)
        row["sampled"] += st["sampled"]
        row["rule_kept"] += st["kept"]
        if cols:
            found.setdefault(job.object_id, []).append(cols)
    return row, found
