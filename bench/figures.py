"""The README's table of current figures, rendered from the saved benchmark results.

    python bench/figures.py                   # print the table
    python bench/figures.py --write README.md # replace the block between the figures markers

Every ``bench/results/*.json`` (written by the ``bench/*.py`` scripts: keys ``name``,
``machine``, ``date``, ``rows``) gives its headline rows: those with a target (the issue's or the
paper's figure to meet), at most ``PER_FILE`` of them in file order; a file without any target
gives its first row. Rows kept from an earlier run carry their own date and machine, which win
over the file's. The README's block must equal this output (tests/test_readme.py), so figures
there are never typed by hand.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
START, END = "<!-- figures:start -->", "<!-- figures:end -->"
PER_FILE = 5


def headline(rows: list[dict]) -> list[dict]:
    """The rows of one results file that the README shows (see the module docstring)."""
    with_target = [r for r in rows if r.get("target")]
    return with_target[:PER_FILE] if with_target else rows[:1]


def _value(row: dict) -> str:
    text = f"{row['value']:.3g} {row['unit']}"
    return f"{text} (target {row['target']})" if row.get("target") else text


def render(results: Path = RESULTS) -> str:
    """The Markdown table over every results file, sorted by file name."""
    lines = ["| benchmark | figure | value | date | machine |", "|---|---|---|---|---|"]
    for path in sorted(results.glob("*.json")):
        doc = json.loads(path.read_text())
        missing = [k for k in ("name", "machine", "date", "rows") if k not in doc]
        if missing:
            raise ValueError(f"{path}: missing keys {missing}")
        for r in headline(doc["rows"]):
            cells = [doc["name"], r["figure"], _value(r), r.get("date", doc["date"]), r.get("machine", doc["machine"])]
            lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def replace_block(text: str, table: str) -> str:
    """``text`` with the lines between the two markers replaced by ``table``."""
    head, sep, rest = text.partition(START + "\n")
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise ValueError(f"the file lacks a line {START!r} followed later by {END!r}")
    return head + sep + table + sep2 + tail


def block(text: str) -> str:
    """What stands between the markers of ``text`` now."""
    return text.partition(START + "\n")[2].partition(END)[0]


def write(path: Path, table: str) -> None:
    """Replace the block in ``path`` atomically (a temporary file beside it, then a rename)."""
    new = replace_block(path.read_text(), table)
    tmp = path.with_name(f".{path.name}.figures.tmp")
    tmp.write_text(new)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", type=Path, default=None, metavar="FILE", help="replace the figures block in FILE")
    ap.add_argument("--results", type=Path, default=RESULTS, help="folder of saved figures")
    args = ap.parse_args(argv)
    table = render(args.results)
    if args.write is None:
        print(table, end="")
    else:
        write(args.write, table)
        print(f"updated {args.write}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
