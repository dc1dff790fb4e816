"""bench/_timing.Results: a rerun of part of a benchmark keeps the other rows it saved earlier,
with their own dates, and the report's speed table shows those dates."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench"


def _results_class():
    spec = importlib.util.spec_from_file_location("bench_timing", BENCH / "_timing.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.Results


def test_a_partial_rerun_keeps_the_other_rows_with_their_date(tmp_path):
    from dextog_dist.evaluation.report import _speed

    Results = _results_class()
    first = Results("ppo")
    first.add("stapler_click: PPO success", 0.9, "share")
    first.add("cap_twist: PPO success", 0.7, "share")
    first.save(tmp_path)
    doc = json.loads((tmp_path / "ppo.json").read_text())
    doc["date"] = "2026-01-02"  # as if saved on another day
    for r in doc["rows"]:
        r.pop("date")
    (tmp_path / "ppo.json").write_text(json.dumps(doc))

    again = Results("ppo")
    again.add("cap_twist: PPO success", 0.8, "share")
    again.save(tmp_path, keep=lambda figure: not figure.startswith("cap_twist:"))
    rows = {r["figure"]: r for r in json.loads((tmp_path / "ppo.json").read_text())["rows"]}
    assert set(rows) == {"stapler_click: PPO success", "cap_twist: PPO success"}
    assert rows["cap_twist: PPO success"]["value"] == 0.8 and rows["cap_twist: PPO success"]["date"] != "2026-01-02"
    assert rows["stapler_click: PPO success"]["value"] == 0.9 and rows["stapler_click: PPO success"]["date"] == "2026-01-02"
    table = "\n".join(_speed(tmp_path))
    assert "stapler_click: PPO success | 0.9 share |  |" in table and "| 2026-01-02 |" in table

    # Without keep the file is this run's rows alone (the behaviour every other benchmark keeps).
    alone = Results("ppo")
    alone.add("pen_press: PPO success", 0.1, "share")
    alone.save(tmp_path)
    assert [r["figure"] for r in json.loads((tmp_path / "ppo.json").read_text())["rows"]] == ["pen_press: PPO success"]
