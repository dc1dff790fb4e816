"""Analytic collision primitives of a hand and their batched, differentiable signed distances.

A hand's collision geometry is a set of capsules, boxes and cylinders, each rigidly attached to a
link (a sphere is a capsule of zero length). Signed distances are exact for each primitive
(negative inside); the hand's distance is the minimum over primitives. All functions are pure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dextog_dist.hand.mjcf_to_urdf import HandAssetError
from dextog_dist.hand.urdf_geometry import UrdfGeom

KINDS = ("capsule", "box", "cylinder")
_EPS = 1e-12  # inside square roots: keeps gradients finite at exactly zero distance


@dataclass(frozen=True)
class Primitive:
    link: str
    kind: str  # one of KINDS
    origin: np.ndarray  # [4, 4] primitive frame in the link frame; capsule/cylinder axis = local z
    params: tuple[float, float, float]  # capsule/cylinder: (radius, half_length, 0); box: half extents


def primitives_from_collisions(collisions: tuple[UrdfGeom, ...], mesh_policy: str) -> list[Primitive]:
    """URDF collision shapes as primitives; meshes are fitted per ``mesh_policy`` or refused."""
    import trimesh

    out = []
    for g in collisions:
        if g.kind == "box":
            out.append(Primitive(g.link, "box", g.origin, tuple(0.5 * s for s in g.size)))
        elif g.kind == "sphere":
            out.append(Primitive(g.link, "capsule", g.origin, (g.size[0], 0.0, 0.0)))
        elif g.kind in ("capsule", "cylinder"):
            out.append(Primitive(g.link, g.kind, g.origin, (g.size[0], 0.5 * g.size[1], 0.0)))
        elif g.kind == "mesh":
            if mesh_policy == "error":
                raise HandAssetError(f"link {g.link!r} has mesh collision geometry and mesh_collision is 'error'")
            mesh = trimesh.load(g.mesh, force="mesh")
            mesh.apply_scale(g.scale)
            if not np.isfinite(mesh.vertices).all() or len(mesh.vertices) == 0:
                raise HandAssetError(f"collision mesh {g.mesh} is empty or has non-finite vertices")
            obb = mesh.bounding_box_oriented
            T, ext = np.asarray(obb.primitive.transform), np.asarray(obb.primitive.extents)
            if mesh_policy == "box":
                out.append(Primitive(g.link, "box", g.origin @ T, tuple(0.5 * ext)))
                continue
            # Capsule along the OBB's longest axis: radius = the larger cross half-extent, so the
            # capsule covers the mesh's cross-section; reorder axes so that axis becomes local z.
            order = np.argsort(ext)  # ascending: the last is the long axis
            R = T[:3, :3][:, [order[0], order[1], order[2]]]
            if np.linalg.det(R) < 0:
                R[:, 0] = -R[:, 0]
            A = np.eye(4)
            A[:3, :3], A[:3, 3] = R, T[:3, 3]
            radius = 0.5 * ext[order[1]]
            half = max(0.5 * ext[order[2]] - radius, 0.0)
            out.append(Primitive(g.link, "capsule", g.origin @ A, (radius, half, 0.0)))
        else:
            raise HandAssetError(f"link {g.link!r}: no primitive for collision kind {g.kind!r}")
    return out


def capsule_sdf(p: torch.Tensor, radius: torch.Tensor, half_length: torch.Tensor) -> torch.Tensor:
    """p: ...,K,P,3 in each capsule's frame; radius, half_length: K -> ...,K,P."""
    r = radius[:, None]
    h = half_length[:, None]
    z = p[..., 2]
    dz = z - torch.maximum(torch.minimum(z, h), -h)
    return torch.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2 + dz ** 2 + _EPS) - r


def box_sdf(p: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """p: ...,K,P,3 in each box's frame; half: K,3 half extents -> ...,K,P."""
    q = p.abs() - half[:, None, :]
    outside = torch.sqrt((q.clamp(min=0) ** 2).sum(-1) + _EPS)
    inside = q.amax(-1).clamp(max=0)
    # sqrt(_EPS) is 1e-6 m: subtract it so a point exactly on a face reads ~0 rather than 1 um.
    return outside - _EPS ** 0.5 + inside


def cylinder_sdf(p: torch.Tensor, radius: torch.Tensor, half_length: torch.Tensor) -> torch.Tensor:
    """p: ...,K,P,3 in each cylinder's frame -> ...,K,P."""
    dr = torch.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2 + _EPS) - radius[:, None]
    dz = p[..., 2].abs() - half_length[:, None]
    d = torch.stack((dr, dz), -1)
    outside = torch.sqrt((d.clamp(min=0) ** 2).sum(-1) + _EPS) - _EPS ** 0.5
    return outside + torch.maximum(dr, dz).clamp(max=0)


def to_local(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """points: B,P,3 world; R: B,K,3,3, t: B,K,3 primitive-to-world -> B,K,P,3 in each frame."""
    # (p - t) R  ==  R^T (p - t) for row vectors, done as one batched matmul per (B, K).
    return (points[:, None, :, :] - t[:, :, None, :]) @ R


def _kind_sdf(kind: str, local: torch.Tensor, prm: torch.Tensor) -> torch.Tensor:
    if kind == "capsule":
        return capsule_sdf(local, prm[:, 0], prm[:, 1])
    if kind == "box":
        return box_sdf(local, prm)
    return cylinder_sdf(local, prm[:, 0], prm[:, 1])


def primitive_sdf(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, kind_index: dict[str, torch.Tensor],
                  params: torch.Tensor) -> torch.Tensor:
    """Signed distance of every point to every primitive.

    points: B,P,3; R: B,K,3,3 and t: B,K,3 (world pose of each primitive); params: K,3;
    kind_index: kind -> indices into K. Returns B,P,K.
    """
    B, P, _ = points.shape
    out = points.new_empty(B, R.shape[1], P)
    for kind, idx in kind_index.items():
        if idx.numel():
            out = out.index_copy(1, idx, _kind_sdf(kind, to_local(points, R[:, idx], t[:, idx]), params[idx]))
    return out.transpose(1, 2)


def hand_sdf(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, kind_index: dict[str, torch.Tensor],
             params: torch.Tensor) -> torch.Tensor:
    """Signed distance from points (B,P,3) to the union of primitives -> B,P (negative inside)."""
    d = None
    for kind, idx in kind_index.items():
        if idx.numel():
            dk = _kind_sdf(kind, to_local(points, R[:, idx], t[:, idx]), params[idx]).amin(1)
            d = dk if d is None else torch.minimum(d, dk)
    return d
