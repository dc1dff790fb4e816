"""Headless pictures: coloured meshes and point sets to PNG (matplotlib Agg, no OpenGL) and
GLB scenes (trimesh) that any glTF viewer opens. Hands, objects and grasps all go through here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dextog_dist.io import atomic_write_bytes


def render_png(meshes: list, path: str | Path, title: str = "", views=((20, -60), (20, 30), (80, -90)),
               max_faces: int = 60000, points: list | None = None, panels: list | None = None) -> Path:
    """Draw meshes (and coloured point sets) from a few viewpoints into one PNG (atomic write).

    ``points``: [(N,3 array, colour)] drawn as dots. ``panels``: a list of (meshes, points,
    title) rows drawn one under the other (then ``meshes``/``points`` are ignored).
    """
    rows = panels if panels is not None else [(meshes, points or [], title)]
    return _render_rows(rows, path, views, max_faces, title if panels is not None else "")


def _render_rows(rows: list, path, views, max_faces: int, suptitle: str) -> Path:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(4 * len(views), 4.2 * len(rows)))
    for r, (meshes, points, title) in enumerate(rows):
        _draw_row(fig, r, len(rows), meshes, points, title, views, max_faces, Poly3DCollection)
    if suptitle:
        fig.suptitle(suptitle)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _draw_row(fig, r, n_rows, meshes, points, title, views, max_faces, Poly3DCollection):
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
    for k, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(n_rows, len(views), r * len(views) + k + 1, projection="3d")
        ax.add_collection3d(Poly3DCollection(tris, facecolors=cols, edgecolors="none"))
        for pts, colour in points:
            pts = np.asarray(pts)
            ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=3, color=colour, depthshade=False)
        for setl, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setl(c - radius, c + radius)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_axis_off()
        if k == 0 and title:
            ax.set_title(title)


def write_glb(meshes: list, path: str | Path) -> Path:
    import trimesh

    scene = trimesh.Scene()
    for i, m in enumerate(meshes):
        scene.add_geometry(m, node_name=f"mesh_{i}")
    return atomic_write_bytes(path, scene.export(file_type="glb"))
