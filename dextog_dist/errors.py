"""Error types shared by the asset readers (hands, objects, datasets)."""


class AssetError(ValueError):
    """An asset file (URDF, mesh, MJCF, parts.json) is missing, malformed or implausible."""


class CheckpointError(AssetError):
    """A checkpoint or policy folder is missing, incomplete, of another format version, or for
    another hand, task or text encoder."""
