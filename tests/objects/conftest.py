from __future__ import annotations

from dextog_dist.objects.families import FAMILIES

FAMILY_NAMES = tuple(FAMILIES)

