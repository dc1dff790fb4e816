"""Pictures of hands (and, later, grasps on objects) without a display.

``scene_meshes`` places a hand's visual meshes by FK; ``render_png`` draws any list of coloured
meshes with matplotlib's Agg backend (no OpenGL needed); ``write_glb`` writes a glTF binary any
viewer opens. Later stages pass object meshes alongside the hand's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dextog_dist.hand.geometry import geom_mesh
from dextog_dist.io import atomic_write_bytes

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


def render_png(meshes: list, path: str | Path, title: str = "", views=((20, -60), (20, 30), (80, -90)),
               max_faces: int = 60000) -> Path:
    """Draw meshes from a few viewpoints into one PNG (atomic write)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tris, cols = [], []
    for m in meshes:
        tris.append(m.vertices[m.faces])
        c = np.asarray(m.visual.face_colors, dtype=float)[:, :4] / 255.0
        # Simple Lambert shading from a fixed light so shapes read in a still picture.
        light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
        shade = 0.45 + 0.55 * np.abs(m.face_normals @ light)
        c[:, :3] *= shade[:, None]
        cols.append(c)
    tris, cols = np.concatenate(tris), np.concatenate(cols)
    if len(tris) > max_faces:  # keep the picture quick: an even subset of faces
        keep = np.linspace(0, len(tris) - 1, max_faces).astype(int)
        tris, cols = tris[keep], cols[keep]
    lo, hi = tris.reshape(-1, 3).min(0), tris.reshape(-1, 3).max(0)
    centre, radius = (lo + hi) / 2, (hi - lo).max() / 2
    fig = plt.figure(figsize=(4 * len(views), 4.2))
    for k, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, len(views), k + 1, projection="3d")
        ax.add_collection3d(Poly3DCollection(tris, facecolors=cols, edgecolors="none"))
        for setl, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setl(c - radius, c + radius)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_axis_off()
    if title:
        fig.suptitle(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def write_glb(meshes: list, path: str | Path) -> Path:
    import trimesh

    scene = trimesh.Scene()
    for i, m in enumerate(meshes):
        scene.add_geometry(m, node_name=f"mesh_{i}")
    return atomic_write_bytes(path, scene.export(file_type="glb"))
