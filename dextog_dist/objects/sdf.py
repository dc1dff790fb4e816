"""Signed distance to an object link: a voxel grid queried by trilinear interpolation.

Why a grid: the object geometry may be any mesh (imported scans, PartNet-Mobility parts), the
grasp optimiser asks millions of queries per second with gradients, and ``grid_sample`` gives
both in one batched call. The grid stores the signed distance to the union of the link's convex
collision pieces (what the simulator collides with):

* unsigned distance: nearest of dense samples on the union's outer surface (samples buried in
  another piece are dropped), via a KD-tree, samples ``spacing`` = 0.7 mm apart within 2.3 cm of
  the surface (error about spacing / 2 right at the surface, quickly smaller further out) and
  2.5 mm apart beyond (error there ~ spacing^2 / d, a fraction of a millimetre);
* sign: inside any convex piece (all its face planes), exact.

Grid spacing 0.6-1.5 mm (about 1.5 million cells per link) with a 2.5 cm margin around the link;
trilinear error near the surface is a fraction of the spacing (tests hold it to 1 mm against
trimesh). Outside the grid the
distance continues as (distance at the grid border) + (distance to the border): a bound that
is only used more than 2.5 cm from the object. Grids are cached by a hash of the pieces.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from dextog_dist.io import atomic_directory, atomic_write_bytes, atomic_write_text, cache_root

SDF_VERSION = "2"
SURFACE_SPACING = 7e-4  # build_grid's fine surface-sample spacing: the grid's error near the surface


@dataclass
class LinkSDF:
    grid: torch.Tensor  # 1,1,D,H,W (z, y, x) signed distance, metres
    lo: torch.Tensor  # 3: grid origin (x, y, z) in the link frame
    span: torch.Tensor  # 3: (size - 1) * voxel per axis (x, y, z)
    margin: float  # the grid box is the link's bounding box grown by this much

    def __post_init__(self):
        # How far below the box distance the interpolated grid can read (see lower_bound): one
        # cell diagonal plus the surface-sample error.
        cells = torch.tensor(self.grid.shape[-1:-4:-1], dtype=self.span.dtype) - 1  # x, y, z
        self.bound_pad = float((self.span / cells).norm()) + SURFACE_SPACING

    def __call__(self, p: torch.Tensor) -> torch.Tensor:
        """p: ...,3 in the link frame -> signed distance ...; differentiable in p."""
        shape = p.shape[:-1]
        flat = p.reshape(-1, 3)
        hi = self.lo + self.span
        inside_box = torch.maximum(torch.minimum(flat, hi), self.lo)
        coords = torch.addcmul(-1 - 2 * self.lo / self.span, inside_box, 2 / self.span)  # x,y,z = W,H,D
        d = F.grid_sample(self.grid, coords.view(1, 1, 1, -1, 3), mode="bilinear", padding_mode="border",
                          align_corners=True).view(-1)
        outside = (flat - inside_box).norm(dim=-1)
        return (d + outside).view(shape)

    def lower_bound(self, p: torch.Tensor) -> torch.Tensor:
        """A lower bound of what ``self(p)`` reads, ...,3 -> ...: the distance to the link's
        bounding box less ``bound_pad``. The box distance alone bounds the true distance but not
        the grid: trilinear interpolation mixes in nodes up to a cell diagonal away, some inside
        the object, so just outside a box face the grid can read a fraction of a millimetre
        below zero. The SDF is 1-Lipschitz, so those nodes read at least (box distance - cell
        diagonal - sample error)."""
        lo, hi = self.lo + self.margin, self.lo + self.span - self.margin
        return (p - torch.maximum(torch.minimum(p, hi), lo)).norm(dim=-1) - self.bound_pad

    def to(self, device=None, dtype=None) -> LinkSDF:
        return LinkSDF(self.grid.to(device=device, dtype=dtype), self.lo.to(device=device, dtype=dtype),
                       self.span.to(device=device, dtype=dtype), self.margin)


def convex_planes(mesh):
    """(normals F,3, offsets F, box lo, box hi) of a convex mesh: n.x <= d inside.

    Coplanar triangles (a cylinder's side quads, a box's faces) are merged, which cuts the
    inside test several-fold.
    """
    n = np.asarray(mesh.face_normals)
    d = np.einsum("ij,ij->i", n, np.asarray(mesh.triangles_center))
    _, first = np.unique(np.round(np.column_stack((n, d)), 7), axis=0, return_index=True)
    first = np.sort(first)
    v = np.asarray(mesh.vertices)
    return n[first], d[first], v.min(0), v.max(0)


def inside_convex(points: np.ndarray, planes, tol: float = 0.0, chunk: int = 262_144) -> np.ndarray:
    """True where a point is strictly inside at least one convex piece (``convex_planes``)."""
    out = np.zeros(len(points), dtype=bool)
    for n, d, lo, hi in planes:
        cand = np.flatnonzero(((points > lo) & (points < hi)).all(axis=1) & ~out)  # box prefilter
        for s in range(0, len(cand), chunk):
            idx = cand[s:s + chunk]
            out[idx] |= ((points[idx] @ n.T) - d < -tol).all(axis=1)
    return out


def _union_surface_samples(pieces: list, spacing: float, seed: int = 0) -> np.ndarray:
    import trimesh

    planes = [convex_planes(m) for m in pieces]
    out = []
    for k, m in enumerate(pieces):
        n = int(np.clip(m.area / spacing ** 2, 200, 400_000))
        pts, face = trimesh.sample.sample_surface(m, n, seed=seed + k)
        pts = np.asarray(pts)
        others = [pl for j, pl in enumerate(planes) if j != k]
        # Keep samples whose small outward step stays out of the other pieces: faces buried in or
        # pressed against another piece are not part of the union's surface.
        probe = pts + 2e-4 * np.asarray(m.face_normals)[face]
        keep = ~inside_convex(probe, others) if others else np.ones(len(pts), bool)
        out.append(pts[keep])
    return np.concatenate(out)


def grid_voxel(pieces: list, margin: float = 0.025, cells: float = 1.5e6) -> float:
    """Voxel size for a link: about ``cells`` cells over its padded box, between 0.6 and 1.5 mm
    (small links such as a pen button get a finer grid for the same memory)."""
    verts = np.concatenate([np.asarray(m.vertices) for m in pieces])
    box = verts.max(0) - verts.min(0) + 2 * margin
    return float(np.clip((box.prod() / cells) ** (1 / 3), 6e-4, 1.5e-3))


def build_grid(pieces: list, voxel: float = 1.5e-3, margin: float = 0.025, spacing: float = 7e-4):
    """-> (grid D,H,W float32, lo (3,), voxel): the signed distance on a regular lattice."""
    from scipy.spatial import cKDTree

    verts = np.concatenate([np.asarray(m.vertices) for m in pieces])
    lo = verts.min(0) - margin
    hi = verts.max(0) + margin
    size = np.ceil((hi - lo) / voxel).astype(int) + 1
    axes = [lo[i] + voxel * np.arange(size[i]) for i in range(3)]
    zz, yy, xx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    q = np.stack((xx.ravel(), yy.ravel(), zz.ravel()), -1)
    # Two levels: a coarse sample set (2.5 mm) bounds every voxel; only voxels within 2.3 cm of the
    # surface ask the fine set (KD-tree queries far from a dense surface are what is slow).
    coarse = cKDTree(_union_surface_samples(pieces, 2.5e-3))
    dist, _ = coarse.query(q, k=1, workers=-1)
    near = np.flatnonzero(dist < 0.023)
    fine = cKDTree(_union_surface_samples(pieces, spacing))
    dist[near], _ = fine.query(q[near], k=1, workers=-1)
    inside = inside_convex(q, [convex_planes(m) for m in pieces])
    grid = np.where(inside, -dist, dist).reshape(size[2], size[1], size[0]).astype(np.float32)
    return grid, lo, voxel


def _key(pieces: list, voxel: float, margin: float) -> str:
    h = hashlib.sha256(f"{SDF_VERSION}:{voxel}:{margin}".encode())
    for m in pieces:
        h.update(np.ascontiguousarray(np.asarray(m.vertices, dtype=np.float64)).tobytes())
        h.update(np.ascontiguousarray(np.asarray(m.faces, dtype=np.int64)).tobytes())
    return h.hexdigest()[:20]


def link_sdf(pieces: list, voxel: float | None = None, margin: float = 0.025) -> LinkSDF:
    """The SDF of a link's convex pieces, built once and cached on disk."""
    voxel = grid_voxel(pieces, margin) if voxel is None else voxel
    folder: Path = cache_root() / "sdf" / _key(pieces, voxel, margin)
    if not (folder / "meta.json").is_file():
        grid, lo, vx = build_grid(pieces, voxel, margin)
        with atomic_directory(folder) as tmp:
            import io

            buf = io.BytesIO()
            np.save(buf, grid)
            atomic_write_bytes(tmp / "grid.npy", buf.getvalue())
            atomic_write_text(tmp / "meta.json", json.dumps({"lo": lo.tolist(), "voxel": vx, "shape": list(grid.shape)}))
    meta = json.loads((folder / "meta.json").read_text())
    grid = torch.from_numpy(np.load(folder / "grid.npy"))
    D, H, W = grid.shape
    span = torch.tensor([(W - 1), (H - 1), (D - 1)], dtype=torch.float32) * meta["voxel"]
    return LinkSDF(grid[None, None], torch.tensor(meta["lo"], dtype=torch.float32), span, margin)
