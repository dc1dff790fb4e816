"""The README stays a user's page: short, figures generated rather than typed, no diary."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _figures():
    spec = importlib.util.spec_from_file_location("bench_figures", ROOT / "bench" / "figures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_figures_block_is_what_bench_figures_renders():
    fig = _figures()
    assert fig.block(README.read_text()) == fig.render(), "run: python bench/figures.py --write README.md"


def test_the_readme_is_at_most_20_kb():
    assert README.stat().st_size <= 20_000


def test_the_readme_is_dated_not_numbered():
    assert not re.search(r"[Ss]ession [0-9]", README.read_text())


def test_write_replaces_only_the_block(tmp_path):
    fig = _figures()
    page = tmp_path / "page.md"
    page.write_text(f"intro\n{fig.START}\nold table\n{fig.END}\noutro\n")
    fig.write(page, "| new |\n")
    assert page.read_text() == f"intro\n{fig.START}\n| new |\n{fig.END}\noutro\n"
    assert [p.name for p in tmp_path.iterdir()] == ["page.md"]  # no temporary file left


def test_headline_rows_prefer_targets_and_are_capped():
    fig = _figures()
    rows = [{"figure": f"f{i}", "value": i, "unit": "u", "target": "t" if i % 2 else ""} for i in range(20)]
    assert [r["figure"] for r in fig.headline(rows)] == ["f1", "f3", "f5", "f7", "f9"]
    assert [r["figure"] for r in fig.headline(rows[:1])] == ["f0"]  # no target: the first row
