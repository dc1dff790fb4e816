"""Trained models shipped with the package, so that a fresh clone starts where the paper's
engine does: from trained RL policies. ``policies/<task>/`` holds one goal-conditioned PPO
policy per task (policy.json version 8 + policy.safetensors, actor and critic in float32,
~0.8 MB each), built by ``bench/bench_ppo.py --ship dextog_dist/models/policies`` (its card,
``policies/README.md``, states the data, budget and figures)."""

from __future__ import annotations

from pathlib import Path

POLICIES = Path(__file__).resolve().parent / "policies"


def shipped_policy(task: str, hand: str) -> Path | None:
    """The shipped policy folder of ``task`` for ``hand``, or None when none ships."""
    import json

    folder = POLICIES / task
    meta = folder / "policy.json"
    if not meta.is_file():
        return None
    try:
        doc = json.loads(meta.read_text())
    except ValueError:
        return folder  # unreadable: the loop's policy check names the file and the problem
    return folder if doc.get("hand") == hand else None
