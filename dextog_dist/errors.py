"""Error types shared by the asset readers (hands, objects, datasets)."""


class AssetError(ValueError):
    """An asset file (URDF, mesh, MJCF, parts.json) is missing, malformed or implausible."""
