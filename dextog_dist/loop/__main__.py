"""python -m dextog_dist.loop [--config configs/local.yaml] [--set A.B=V ...] [--resume]

Runs the closed loop (see ``dextog_dist.loop.driver``): locally on a private loopback Ray
cluster by default, or on a cluster with ``--set loop.ray_address=auto`` (``ray job submit``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def load_adapters(name: str):
    """The actor factories (``loop.adapters``, the Ray adapters in ``actors/`` by default), loaded
    by name at the edge: the library itself never imports them."""
    import importlib

    from dextog_dist.config import ConfigError

    try:
        mod = importlib.import_module(name)
    except ImportError as e:
        raise ConfigError(f"loop.adapters: cannot import {name!r} ({e})") from e
    missing = [f for f in ADAPTER_FACTORIES if not callable(getattr(mod, f, None))]
    if missing:
        raise ConfigError(f"loop.adapters: {name!r} lacks the factories {missing}")
    return mod


ADAPTER_FACTORIES = ("store_actor", "synthesiser_actors", "sampler_actors", "verifier_actors", "learner_actor",
                     "policy_learner_actor")


def main(argv: list[str] | None = None) -> int:
    from dextog_dist.loop import raylocal  # noqa: F401  (sets Ray's loopback variable before ray is imported)

    ap = argparse.ArgumentParser(prog="python -m dextog_dist.loop", description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=Path("configs/local.yaml") if Path("configs/local.yaml").is_file() else None)
    ap.add_argument("--set", action="append", default=[], metavar="A.B=VALUE")
    ap.add_argument("--resume", action="store_true", help="continue the run in run_dir from its store and checkpoint")
    args = ap.parse_args(argv)
    from dextog_dist.config import ConfigError, load_config
    from dextog_dist.errors import AssetError
    from dextog_dist.loop.driver import run

    try:
        cfg = load_config(args.config, args.set)
        run(cfg, load_adapters(cfg.loop.adapters), resume=args.resume)
    except (ConfigError, AssetError, KeyError, ValueError) as e:
        import os

        if os.environ.get("DEXTOG_DEBUG"):
            raise
        print(f"dextog loop: {e.args[0] if e.args else e}", file=sys.stderr)
        return 2
    print((Path(cfg.run_dir) / "report.md").read_text())
    print(f"dataset: {Path(cfg.run_dir) / 'dataset'}; log: {Path(cfg.run_dir) / 'loop_log.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
