"""Pictures of hands: ``scene_meshes`` places a hand's visual meshes by FK, coloured, for
``dextog_dist.visual.render_png`` / ``write_glb`` (re-exported here)."""

from __future__ import annotations

import numpy as np

from dextog_dist.hand.geometry import geom_mesh
from dextog_dist.visual import render_png, write_glb  # noqa: F401  (re-exported)

HAND_COLOUR = (0.85, 0.72, 0.60, 1.0)


def scene_meshes(hand, lp, colour=HAND_COLOUR) -> list:
    """Visual meshes of one hand pose: ``lp`` is one element of ``hand.link_poses(...)``."""
    import trimesh

    T = lp.matrix().detach().double().cpu().numpy()
    index = {n: i for i, n in enumerate(hand.link_names)}
    out = []
    for g in hand.visuals:
        m = geom_mesh(g)
        m.apply_transform(T[index[g.link]])
        # A plain colour replaces whatever the asset carried (Allegro's OBJs bring textures).
        m.visual = trimesh.visual.ColorVisuals(m, face_colors=(np.array(colour) * 255).astype(np.uint8))
        out.append(m)
    return out
