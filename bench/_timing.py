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

    def save(self, folder=None) -> None:
        import datetime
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
        doc = {"name": self.name, "machine": machine, "date": datetime.date.today().isoformat(), "rows": self.rows}
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{self.name}.json.tmp"
        tmp.write_text(json.dumps(doc, indent=1) + "\n")
        tmp.replace(folder / f"{self.name}.json")
        print(f"saved {folder / (self.name + '.json')}")
