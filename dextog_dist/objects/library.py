"""The benchmark set: 80 generated objects, 16 per family with fixed seeds, and a fixed 9:1
seen/unseen split stratified by family (72 seen, 8 unseen)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from dextog_dist.io import atomic_write_text
from dextog_dist.objects.export import GENERATOR_VERSION, generated_object, objects_cache

FAMILY_ORDER = ("stapler", "spray_press", "spray_trigger", "bottle", "pen")
SEEDS_PER_FAMILY = 16
# Unseen objects, listed (drawn once from a seeded permutation and frozen here): two per family
# for three families and one for the other two, 8 of 80.
UNSEEN_SEEDS = {"stapler": (3, 11), "spray_press": (6, 13), "spray_trigger": (1, 10), "bottle": (8,), "pen": (14,)}


@dataclass(frozen=True)
class ObjectEntry:
    family: str
    seed: int
    split: str  # "seen" | "unseen"

    @property
    def object_id(self) -> str:
        return f"{self.family}_{self.seed:03d}"


def benchmark_set(families: tuple[str, ...] = FAMILY_ORDER, per_family: int = SEEDS_PER_FAMILY) -> list[ObjectEntry]:
    unknown = sorted(set(families) - set(FAMILY_ORDER))
    if unknown:
        raise ValueError(f"unknown families {unknown}; families: {FAMILY_ORDER}")
    if not 1 <= per_family <= SEEDS_PER_FAMILY:
        raise ValueError(f"per_family must be in 1..{SEEDS_PER_FAMILY}, got {per_family}")
    return [ObjectEntry(f, s, "unseen" if s in UNSEEN_SEEDS[f] else "seen")
            for f in families for s in range(per_family)]


def build_benchmark(entries: list[ObjectEntry], with_sdf: bool = True, progress: bool = True) -> Path:
    """Generate every object (and its SDF grids) into the cache; write ``benchmark.json``."""
    from tqdm import tqdm

    from dextog_dist.objects.model import ObjectModel

    rows = []
    for e in tqdm(entries, desc="objects", unit="obj", disable=not progress):
        folder = generated_object(e.family, e.seed)
        if with_sdf:
            ObjectModel(folder).sdf_grids()
        rows.append({"id": e.object_id, "family": e.family, "seed": e.seed, "split": e.split, "folder": str(folder)})
    out = objects_cache() / "benchmark.json"
    atomic_write_text(out, json.dumps({"generator_version": GENERATOR_VERSION, "objects": rows}, indent=1) + "\n")
    return out


def resolve_object(text: str):
    """An object id like bottle_003 (generated, cached), an imported object's id (``dextog objects
    import`` / ``import-partnet`` register it) or an object folder path -> ObjectModel."""
    from pathlib import Path

    from dextog_dist.objects.model import ObjectModel
    from dextog_dist.objects.validate import registered_object

    if Path(text).is_dir():
        return ObjectModel.load(text)
    imported = registered_object(text)
    if imported is not None:
        return ObjectModel.load(imported)
    family, _, seed = text.rpartition("_")
    if not family or not seed.isdigit() or family not in FAMILY_ORDER:
        raise ValueError(f"object {text!r}: expected FAMILY_SEED (e.g. bottle_003), the id of an imported object "
                         "(dextog objects import / import-partnet) or an object folder")
    return ObjectModel.generated(family, int(seed))
