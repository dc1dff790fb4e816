"""The package's layering, read from the source: low layers import nothing above them, the
library never imports the Ray adapters (``actors/``), and ``grasp`` does not reach into ``sim``."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "dextog_dist"
LOW = ("hand", "objects", "language", "records", "dataset", "pose")
HIGH = ("grasp", "diffusion", "sim", "rl", "loop", "stages", "evaluation")


def _imports() -> dict[str, set[str]]:
    """Module path (relative, e.g. ``grasp/rules.py``) -> the top-level names it imports
    (``dextog_dist.X`` -> X; ``actors`` stays ``actors``), including imports inside functions."""
    out = {}
    for path in PKG.rglob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                mods = [node.module]
            for m in mods:
                parts = m.split(".")
                if parts[0] == "dextog_dist" and len(parts) > 1:
                    names.add(parts[1])
                elif parts[0] == "actors":
                    names.add("actors")
        out[str(path.relative_to(PKG))] = names
    return out


def test_the_library_never_imports_the_ray_adapters():
    bad = sorted(m for m, names in _imports().items() if "actors" in names)
    assert bad == [], f"these import actors/ (the entry point injects it): {bad}"


def test_low_layers_import_nothing_above_them():
    bad = []
    for mod, names in _imports().items():
        layer = mod.split("/")[0].removesuffix(".py")
        if layer in LOW:
            bad += [(mod, n) for n in sorted(names & set(HIGH))]
    assert bad == []


def test_grasp_does_not_import_sim():
    bad = sorted(m for m, names in _imports().items() if m.startswith("grasp/") and "sim" in names)
    assert bad == []


def test_the_checker_sees_imports_inside_functions():
    # The layering must not pass by missing lazy imports: most of the library imports lazily.
    assert "sim" in _imports()["stages/synthesis.py"] and "grasp" in _imports()["stages/synthesis.py"]


def test_the_entry_point_loads_the_adapters_by_name():
    import pytest

    from dextog_dist.config import ConfigError, load_config
    from dextog_dist.loop.__main__ import ADAPTER_FACTORIES, load_adapters

    mod = load_adapters(load_config(None, []).loop.adapters)
    assert all(callable(getattr(mod, f)) for f in ADAPTER_FACTORIES)
    with pytest.raises(ConfigError, match="lacks the factories"):
        load_adapters("json")
    with pytest.raises(ConfigError, match="cannot import"):
        load_adapters("no_such_adapters")
    with pytest.raises(ConfigError, match="module name"):
        load_config(None, ["loop.adapters=../x"])


ORDER = ("pose", "errors", "io", "models", "urdf", "visual", "language", "tasks", "hand", "objects", "records", "dataset",
         "config", "grasp", "diffusion", "sim", "rl", "stages", "loop", "evaluation", "cli")


def test_every_import_points_down_the_layer_order():
    """One order for the whole package: a module imports only layers below its own (so no cycle)."""
    rank = {name: i for i, name in enumerate(ORDER)}
    bad = []
    for mod, names in _imports().items():
        layer = mod.split("/")[0].removesuffix(".py")
        if layer in ("__init__", "__main__"):
            continue
        assert layer in rank, f"{mod}: layer {layer!r} is not in ORDER"
        bad += [(mod, n) for n in sorted(names) if n != "actors" and rank.get(n, -1) > rank[layer]]
    assert bad == []
