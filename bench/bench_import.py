"""PartNet-Mobility import time per object: CoACD (cold and cached) against the folder's V-HACD hulls.

    python bench/bench_import.py [--repeats 3]

The objects are the tests' PartNet-format folders (tests/objects/partnet_folders.py: a capped
bottle on a helper-link cap joint, a hinged stapler), plus the bottle with a waisted, finely
tessellated body (a non-convex revolved profile of 96 sections, as real bottle meshes are) so
that CoACD has real work. Each import runs in a fresh cache (cold) and again with CoACD's cache
filled (cached); wall-clock seconds on this machine's cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from _timing import Results  # noqa: E402


def _waisted(folder: Path) -> Path:
    """The fixture bottle with a waisted body of 96 sections (non-convex)."""
    import trimesh

    from tests.objects.partnet_folders import Y_UP, _obj, partnet_bottle_folder

    partnet_bottle_folder(folder)
    z = np.linspace(-0.5, 0.25, 24)
    r = 0.25 - 0.04 * np.exp(-((z + 0.1) / 0.12) ** 2)  # a grip waist around mid-height
    body = trimesh.creation.revolve(np.column_stack([np.r_[0, r, 0], np.r_[z[0], z, z[-1]]]), sections=96)
    body.apply_transform(Y_UP)
    body.apply_translation((0.01, 0, 0))
    (folder / "textured_objs" / "original-1.obj").write_text(_obj(body))
    return folder


def _time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        os.environ["DEXTOG_CACHE"] = tempfile.mkdtemp(prefix="dextog-bench-import-")
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    os.environ["DEXTOG_CACHE"] = tempfile.mkdtemp(prefix="dextog-bench-import-")
    from dextog_dist.objects.partnet import import_partnet
    from tests.objects.partnet_folders import partnet_bottle_folder, partnet_stapler_folder

    root = Path(tempfile.mkdtemp(prefix="dextog-bench-partnet-"))
    objects = {"bottle": (partnet_bottle_folder(root / "bottle"), "bottle"),
               "waisted bottle": (_waisted(root / "waisted"), "bottle"),
               "stapler": (partnet_stapler_folder(root / "stapler"), "stapler")}
    import_partnet(objects["bottle"][0], "bottle", collision="vhacd")  # imports and first-use costs
    res = Results("import")
    print(f"machine: {os.cpu_count()} cores; median of {args.repeats} imports, each in a fresh cache")
    print(f"{'object':16s} {'collision':14s} {'seconds':>8s} {'pieces':>7s}")
    for name, (folder, family) in objects.items():
        paths = [("coacd", "coacd (cold)"), ("coacd", "coacd (cached)")]
        if (folder / "textured_objs" / "original-1_vhacd.obj").is_file() and name != "waisted bottle":
            paths.append(("vhacd", "vhacd"))
        for collision, label in paths:
            if label == "coacd (cached)":
                os.environ["DEXTOG_CACHE"] = tempfile.mkdtemp(prefix="dextog-bench-import-")
                import_partnet(folder, family, collision="coacd")  # fill the CoACD cache
                cache = os.environ["DEXTOG_CACHE"]

                def run():  # a new object folder, the decompositions from the cache
                    import shutil

                    shutil.rmtree(Path(cache) / "objects", ignore_errors=True)
                    import_partnet(folder, family, collision="coacd")

                ts = []
                for _ in range(args.repeats):
                    t = time.perf_counter()
                    run()
                    ts.append(time.perf_counter() - t)
                sec = statistics.median(ts)
            else:
                sec = _time(lambda: import_partnet(folder, family, collision=collision), args.repeats)
            rep = import_partnet(folder, family, collision=collision)
            print(f"{name:16s} {label:14s} {sec:8.2f} {sum(rep.pieces.values()):7d}")
            res.add(f"import-partnet, {name}, {label}", sec, "s")
    res.save()


if __name__ == "__main__":
    main()
