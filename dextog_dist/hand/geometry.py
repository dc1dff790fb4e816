"""Fixed point sets on a hand, computed once from its meshes and primitives (numpy, link frames).

* Surface cloud: an area-weighted sample of the visual meshes, split across links by area (the
  largest-remainder rule makes the total exactly N), seeded, so every run sees the same points.
* Primitive surface samples: for self-penetration and contact candidates.
* Contact candidates: points on the pad side of a link's collision surface, spread out by
  farthest-point sampling.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from dextog_dist.hand.mjcf_to_urdf import HandAssetError
from dextog_dist.hand.primitives import Primitive
from dextog_dist.urdf import UrdfGeom


def geom_mesh(g: UrdfGeom):
    """A trimesh of one URDF geometry in its link frame."""
    import trimesh

    if g.kind == "mesh":
        try:
            m = trimesh.load(g.mesh, force="mesh")
        except Exception as e:
            raise HandAssetError(f"could not read mesh {g.mesh}: {e}") from e
        if len(m.faces) == 0 or not np.isfinite(m.vertices).all():
            raise HandAssetError(f"mesh {g.mesh} is empty or has non-finite vertices")
        m.apply_scale(g.scale)
    elif g.kind == "box":
        m = trimesh.creation.box(extents=g.size)
    elif g.kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=3, radius=g.size[0])
    elif g.kind == "capsule":
        m = trimesh.creation.capsule(height=g.size[1], radius=g.size[0], count=[24, 24])
    else:
        m = trimesh.creation.cylinder(radius=g.size[0], height=g.size[1], sections=32)
    m.apply_transform(g.origin)
    return m


def primitive_mesh(p: Primitive):
    """A trimesh of one primitive in its link frame (capsule/cylinder axis along local z)."""
    import trimesh

    a, b, c = p.params
    if p.kind == "capsule":
        m = (trimesh.creation.icosphere(subdivisions=3, radius=a) if b == 0
             else trimesh.creation.capsule(height=2 * b, radius=a, count=[24, 24]))
    elif p.kind == "box":
        m = trimesh.creation.box(extents=(2 * a, 2 * b, 2 * c))
    else:
        m = trimesh.creation.cylinder(radius=a, height=2 * b, sections=48)
    m.apply_transform(p.origin)
    return m


def _largest_remainder(weights: np.ndarray, total: int) -> np.ndarray:
    share = weights / weights.sum() * total
    n = np.floor(share).astype(int)
    for i in np.argsort(-(share - n))[: total - n.sum()]:
        n[i] += 1
    return n


def surface_cloud(visuals: tuple[UrdfGeom, ...], links: list[str], n: int, seed: int = 0):
    """-> (points N,3 in link frames, link index N) sorted by link index."""
    import trimesh

    by_link = defaultdict(list)
    for g in visuals:
        by_link[g.link].append(geom_mesh(g))
    names = [l for l in links if l in by_link]
    if not names:
        raise HandAssetError("the hand has no visual geometry to sample a surface cloud from")
    meshes = [trimesh.util.concatenate(by_link[l]) for l in names]
    counts = _largest_remainder(np.array([m.area for m in meshes]), n)
    pts, idx = [], []
    for k, (l, m, c) in enumerate(zip(names, meshes, counts)):
        if c == 0:
            continue
        p, _ = trimesh.sample.sample_surface(m, int(c), seed=seed + k)
        pts.append(np.asarray(p))
        idx.append(np.full(int(c), links.index(l)))
    return np.concatenate(pts), np.concatenate(idx)


def primitive_samples(prims: list[Primitive], n_per: int, seed: int = 0):
    """-> (points, normals, primitive index), n_per per primitive, in link frames."""
    import trimesh

    pts, nrm, idx = [], [], []
    for k, p in enumerate(prims):
        m = primitive_mesh(p)
        s, face = trimesh.sample.sample_surface(m, n_per, seed=seed + k)
        pts.append(np.asarray(s))
        nrm.append(np.asarray(m.face_normals[face]))
        idx.append(np.full(n_per, k))
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(idx)


def farthest_points(x: np.ndarray, n: int) -> np.ndarray:
    """Indices of n points chosen greedily far apart, starting from the first (deterministic)."""
    chosen = [0]
    d = np.linalg.norm(x - x[0], axis=1)
    for _ in range(1, min(n, len(x))):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(x - x[i], axis=1))
    return np.array(chosen)


def contact_candidates(prims: list[Primitive], link: str, n: int, normal, min_cos: float, seed: int = 0,
                       exposed=None):
    """n points (and outward normals) on ``link``'s collision surface facing ``normal``.

    ``exposed(points) -> bool mask`` drops samples buried inside the hand's other primitives
    (a palm box face under the thumb base is not a contact surface).
    """
    mine = [p for p in prims if p.link == link]
    if not mine:
        raise HandAssetError(f"contact link {link!r} has no collision primitive")
    pts, nrm, _ = primitive_samples(mine, 512, seed)
    want = np.asarray(normal, dtype=float)
    want = want / np.linalg.norm(want)
    keep = nrm @ want >= min_cos
    if exposed is not None:
        keep &= exposed(pts)
    if keep.sum() < n:
        raise HandAssetError(f"contact link {link!r}: only {keep.sum()} surface samples face {normal}, {n} asked")
    pts, nrm = pts[keep], nrm[keep]
    sel = farthest_points(pts, n)
    return pts[sel], nrm[sel]
