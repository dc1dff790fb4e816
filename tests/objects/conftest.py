from __future__ import annotations

import pytest

from dextog_dist.objects.families import FAMILIES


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


FAMILY_NAMES = tuple(FAMILIES)
