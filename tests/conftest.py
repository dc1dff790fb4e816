"""Shared fixtures: one private asset cache per test session, hand models built once."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest

# A private cache, set before any dextog_dist import resolves it: tests exercise the conversion
# itself and never read a developer's stale cache. Made only where none is set (the xdist
# workers inherit the controller's) and removed when the process that made it exits, the
# controller, which outlives its workers: each run left ~160 MB in /tmp before.
if "DEXTOG_CACHE" not in os.environ:
    os.environ["DEXTOG_CACHE"] = tempfile.mkdtemp(prefix="dextog-test-cache-")
    atexit.register(shutil.rmtree, os.environ["DEXTOG_CACHE"], ignore_errors=True)

HANDS = ("shadow", "allegro")


def pytest_configure(config):
    """Under pytest-xdist (the README's ``-n 2``), each worker takes its share of the cores
    for torch: two workers each running 2-thread torch on 2 cores slow each other down far more
    than the parallelism gains (torch's default is one thread per core per process)."""
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers:
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // int(workers)))


def pytest_collection_modifyitems(config, items):
    """The grouped Ray tests first (a stable sort): they run on one worker, one after another,
    and are the longest stretch of the suite, so the other worker fills in beside them instead
    of idling once they start late."""
    items.sort(key=lambda item: item.get_closest_marker("xdist_group") is None)


@pytest.fixture(scope="session")
def hand_models():
    from dextog_dist.hand.model import HandModel

    cache = {}

    def get(name: str, dtype=None):
        import torch

        key = (name, dtype or torch.float32)
        if key not in cache:
            cache[key] = HandModel.from_name(name, dtype=key[1])
        return cache[key]

    return get


@pytest.fixture(scope="session")
def shadow(hand_models):
    return hand_models("shadow")


def random_pose(hand, n: int, seed: int = 0, wrist: bool = True):
    """Random grasp poses: joints uniform in their limits, random wrist rotation and translation."""
    import torch


    g = torch.Generator().manual_seed(seed)
    lo, hi = hand.joint_lower.cpu(), hand.joint_upper.cpu()
    q = lo + (hi - lo) * torch.rand(n, hand.num_joints, generator=g, dtype=lo.dtype)
    pose = hand.reference_pose(n)
    pose.qpos = q.to(hand.device)
    if wrist:
        pose.rot6d = torch.randn(n, 6, generator=g, dtype=lo.dtype).to(hand.device)
        pose.trans = (0.1 * torch.randn(n, 3, generator=g, dtype=lo.dtype)).to(hand.device)
    return pose


@pytest.fixture(scope="session")
def objects():
    """ObjectModel per (family, seed), built once per session (SDF grids on first query)."""
    from dextog_dist.objects.model import ObjectModel

    cache = {}

    def get(family: str, seed: int = 0):
        if (family, seed) not in cache:
            cache[family, seed] = ObjectModel.generated(family, seed)
        return cache[family, seed]

    return get
