"""Convex building blocks for procedural objects, as deterministic trimesh meshes.

Every piece is convex by construction (a box, a cylinder, a frustum, an extruded convex
polygon, or the hull of given points), so a piece is at once a visual mesh, a collision hull
for SAPIEN and an exact inside test (all face planes). Vertex order is fixed by the parameters,
which keeps exported files byte-identical for a given seed.
"""

from __future__ import annotations

import numpy as np


def _hull(points: np.ndarray):
    import trimesh

    m = trimesh.convex.convex_hull(np.asarray(points, dtype=np.float64))
    if not m.is_volume:
        raise ValueError("degenerate piece: its hull has no volume")
    return m


def box(extents, centre=(0.0, 0.0, 0.0), rot: np.ndarray | None = None):
    """Axis-aligned box (then rotated by ``rot`` about its centre)."""
    e = np.asarray(extents, dtype=float) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * e
    if rot is not None:
        corners = corners @ np.asarray(rot).T
    return _hull(corners + np.asarray(centre))


def ring(radius_x: float, radius_y: float, z: float, n: int, phase: float = 0.0) -> np.ndarray:
    a = phase + 2 * np.pi * np.arange(n) / n
    return np.stack((radius_x * np.cos(a), radius_y * np.sin(a), np.full(n, z)), -1)


def frustum(r0: float, r1: float, z0: float, z1: float, n: int = 32, xy=(0.0, 0.0), squash: float = 1.0):
    """Cone frustum along z from radius r0 at z0 to r1 at z1 (cylinder when r0 == r1).

    ``squash`` scales y (elliptic sections); ``n`` sides (a low n gives a prism, e.g. 6: hexagonal).
    """
    pts = np.concatenate((ring(r0, r0 * squash, z0, n), ring(r1, r1 * squash, z1, n)))
    pts[:, :2] += np.asarray(xy)
    return _hull(pts)


def cylinder(r: float, z0: float, z1: float, n: int = 32, xy=(0.0, 0.0), squash: float = 1.0):
    return frustum(r, r, z0, z1, n, xy, squash)


def rounded_rect(width: float, depth: float, corner: float, n_corner: int = 6) -> np.ndarray:
    """A convex rounded rectangle (centred, in xy) as a polygon, corners of radius ``corner``."""
    corner = min(corner, width / 2 - 1e-4, depth / 2 - 1e-4)
    pts = []
    for cx, cy, a0 in ((1, 1, 0.0), (-1, 1, 0.5 * np.pi), (-1, -1, np.pi), (1, -1, 1.5 * np.pi)):
        c = np.array([cx * (width / 2 - corner), cy * (depth / 2 - corner)])
        for k in range(n_corner + 1):
            a = a0 + 0.5 * np.pi * k / n_corner
            pts.append(c + corner * np.array([np.cos(a), np.sin(a)]))
    return np.array(pts)


def prism(polygon: np.ndarray, z0: float, z1: float, xy=(0.0, 0.0)):
    """Extrude a convex xy polygon from z0 to z1."""
    poly = np.asarray(polygon) + np.asarray(xy)
    lo = np.column_stack((poly, np.full(len(poly), z0)))
    hi = np.column_stack((poly, np.full(len(poly), z1)))
    return _hull(np.concatenate((lo, hi)))


def extrude_y(profile_xz: np.ndarray, y0: float, y1: float):
    """Extrude a convex polygon given in the xz plane along y (side profiles: stapler, trigger)."""
    p = np.asarray(profile_xz)
    a = np.column_stack((p[:, 0], np.full(len(p), y0), p[:, 1]))
    b = np.column_stack((p[:, 0], np.full(len(p), y1), p[:, 1]))
    return _hull(np.concatenate((a, b)))


def hull(points) -> object:
    return _hull(np.asarray(points))


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
