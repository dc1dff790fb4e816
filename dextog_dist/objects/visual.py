"""Pictures of objects: links at a joint state, labelled parts as coloured dots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dextog_dist.visual import render_png

LINK_COLOURS = ((0.72, 0.74, 0.78, 1.0), (0.35, 0.55, 0.85, 1.0))  # base, moving link
LABEL_COLOURS = ((0.9, 0.2, 0.2), (0.1, 0.7, 0.2), (0.9, 0.6, 0.1), (0.6, 0.2, 0.8))


def object_meshes(obj, q: float) -> list:
    """The object's pieces placed at joint state q, coloured by link."""
    import trimesh

    R, t = obj.link_poses(q)
    out = []
    for i, link in enumerate(obj.links):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[0, i].double().numpy(), t[0, i].double().numpy()
        for m in obj.visuals[link] or obj.pieces[link]:
            m = m.copy()
            m.apply_transform(T)
            m.visual = trimesh.visual.ColorVisuals(m, face_colors=(np.array(LINK_COLOURS[i]) * 255).astype(np.uint8))
            out.append(m)
    return out


def object_sheet(obj, path: str | Path) -> Path:
    """The object at rest and at its joint limit, labelled parts drawn as dots."""
    rows = []
    for q, name in ((0.0, "rest"), (obj.joint.upper, "joint limit")):
        pts = [(obj.label_points(lab, q)[0][0].numpy(), LABEL_COLOURS[k % len(LABEL_COLOURS)])
               for k, lab in enumerate(sorted(obj.labels))]
        pts += [(obj.label_point(p, q).numpy(), (0.0, 0.0, 0.0)) for p in sorted(obj.label_positions)]
        theta = float(obj.theta(obj.joint_states(q))[0])
        rows.append((object_meshes(obj, q), pts, f"{obj.id} {name} (q={q:.3g}, theta={theta:.2f})"))
    labels = ", ".join(sorted(obj.labels) + sorted(obj.label_positions))
    return render_png([], path, title=f"{obj.id}: {labels}", panels=rows)
