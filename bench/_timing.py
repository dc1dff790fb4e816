"""Shared timing helper for the benchmarks (median wall-clock milliseconds after warm-up)."""

from __future__ import annotations

import statistics
import time


def timed(fn, repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


class Results:
    """The figures a benchmark prints, also saved to ``bench/results/<name>.json`` with the
    machine and date, for the speed table of ``dextog report``."""

    def __init__(self, name: str):
        self.name, self.rows = name, []

    def add(self, figure: str, value: float, unit: str, target: str = "") -> None:
        self.rows.append({"figure": figure, "value": float(value), "unit": unit, "target": target})

    def save(self, folder=None, keep=None) -> None:
        """Write the figures (atomically). ``keep``: a predicate on figure names: the saved file's
        rows it accepts, and that this run did not measure, stay (each with the date and machine
        it was measured on), so a benchmark rerun for part of its rows loses none of the others.
        The read and the write happen under a lock: two runs may save side by side."""
        import datetime
        import fcntl
        import json
        import os
        import platform
        from pathlib import Path

        import torch

        folder = Path(folder or Path(__file__).parent / "results")
        machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                   f"torch {torch.__version__} ({torch.get_num_threads()} threads)")
        if torch.cuda.is_available():
            machine += f", {torch.cuda.get_device_name(0)}"
        today = datetime.date.today().isoformat()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{self.name}.json"
        with open(folder / f".{self.name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            rows = [{**r, "date": today, "machine": machine} for r in self.rows]
            if keep is not None and path.is_file():
                old = json.loads(path.read_text())
                mine = {r["figure"] for r in rows}
                rows = [{"date": old["date"], "machine": old["machine"], **r} for r in old["rows"]
                        if keep(r["figure"]) and r["figure"] not in mine] + rows
            doc = {"name": self.name, "machine": machine, "date": today, "rows": rows}
            tmp = folder / f".{self.name}.json.tmp"
            tmp.write_text(json.dumps(doc, indent=1) + "\n")
            tmp.replace(path)
        print(f"saved {path}")
