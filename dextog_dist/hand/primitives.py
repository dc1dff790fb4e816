"""Analytic collision primitives of a hand and their batched, differentiable signed distances.

A hand's collision geometry is a set of capsules, boxes and cylinders, each rigidly attached to a
link (a sphere is a capsule of zero length). Signed distances are exact for each primitive
(negative inside); the hand's distance is the minimum over primitives. All functions are pure.

Speed (the hot path of synthesis and refinement: thousands of object points against thousands
of hands). Everything a primitive's distance needs that is linear in the query point comes out
of one batched GEMM per chunk of hands: for an axial primitive (capsule, cylinder) with centre c
and axis u, the axial coordinate s = p.u - c.u and |p - c|^2 = |p|^2 - 2 p.c + |c|^2; for a box
its three local coordinates. The rest is a short elementwise tail on data that stays in cache.
Gradients do not go back through that dense pass: the nearest primitive of each point is found
without autograd and its distance recomputed exactly, differentiably, from the local frame
(the gradient of a minimum is the gradient of its argmin, so this is the same gradient).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dextog_dist.hand.mjcf_to_urdf import HandAssetError
from dextog_dist.urdf import UrdfGeom

KINDS = ("capsule", "box", "cylinder")
_EPS = 1e-12  # inside square roots: keeps gradients finite at exactly zero distance
_CHUNK = 32  # hands per GEMM chunk: its intermediates (32 x P x ~40 floats) stay in cache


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
    """p: ...,3 in the capsule's frame (axis z); radius, half_length broadcast to p[..., 0]."""
    z = p[..., 2]
    dz = z - torch.maximum(torch.minimum(z, half_length), -half_length)
    return torch.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2 + dz ** 2 + _EPS) - radius


def box_sdf(p: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """p: ...,3 in the box's frame; half: ...,3 half extents (broadcast)."""
    q = p.abs() - half
    # sqrt(_EPS) is 1e-6 m: subtract it so a point exactly on a face reads ~0 rather than 1 um.
    return torch.sqrt((q.clamp(min=0) ** 2).sum(-1) + _EPS) - _EPS ** 0.5 + q.amax(-1).clamp(max=0)


def cylinder_sdf(p: torch.Tensor, radius: torch.Tensor, half_length: torch.Tensor) -> torch.Tensor:
    """p: ...,3 in the cylinder's frame (axis z)."""
    dr = torch.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2 + _EPS) - radius
    dz = p[..., 2].abs() - half_length
    outside = torch.sqrt(dr.clamp(min=0) ** 2 + dz.clamp(min=0) ** 2 + _EPS) - _EPS ** 0.5
    return outside + torch.maximum(dr, dz).clamp(max=0)


class PrimitiveTable:
    """Constant description of K primitives, ordered capsules, then cylinders, then boxes."""

    def __init__(self, kinds: list[str], params: torch.Tensor):
        code = {"capsule": 0, "cylinder": 1, "box": 2}
        bad = sorted(set(kinds) - set(code))
        if bad:
            raise ValueError(f"unknown primitive kinds {bad}")
        order = sorted(range(len(kinds)), key=lambda i: code[kinds[i]])
        if order != list(range(len(kinds))):
            raise ValueError("primitives must be ordered capsules, cylinders, boxes (use PrimitiveTable.order)")
        dev = params.device
        self.kind = torch.tensor([code[k] for k in kinds], device=dev)
        self.params = params  # K,3
        self.n_capsule = kinds.count("capsule")
        self.n_axial = self.n_capsule + kinds.count("cylinder")
        self.n_box = kinds.count("box")

    @staticmethod
    def order(kinds: list[str]) -> list[int]:
        code = {"capsule": 0, "cylinder": 1, "box": 2}
        return sorted(range(len(kinds)), key=lambda i: code[kinds[i]])

    def __len__(self) -> int:
        return self.kind.numel()


def to_local(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """points: B,P,3 world; R: B,K,3,3, t: B,K,3 primitive-to-world -> B,K,P,3 in each frame."""
    # (p - t) R  ==  R^T (p - t) for row vectors, done as one batched matmul per (B, K).
    return (points[:, None, :, :] - t[:, :, None, :]) @ R


def _linear_weights(R: torch.Tensor, t: torch.Tensor, table: PrimitiveTable) -> torch.Tensor:
    """B,C,4: W @ [p; 1] gives, per axial primitive, s and |p-c|^2 - |p|^2; per box, 3 coords."""
    A = table.n_axial
    u, c = R[:, :A, :, 2], t[:, :A]  # B,A,3
    Ws = torch.cat((u, -(u * c).sum(-1, keepdim=True)), -1)  # B,A,4
    Wq = torch.cat((-2 * c, (c * c).sum(-1, keepdim=True)), -1)
    Rb, tb = R[:, A:].transpose(-1, -2), t[:, A:]  # rows = box axes
    Wb = torch.cat((Rb, -(Rb @ tb[..., None])), -1).flatten(1, 2)  # B,3*Kb,4
    return torch.cat((Ws, Wq, Wb), 1)


def _dense_tail(Y: torch.Tensor, pp: torch.Tensor, table: PrimitiveTable, reduce: bool):
    """Y: b,C,P from the GEMM (primitives along dim 1, points contiguous), pp: b,1,P = |p|^2
    -> distances b,K,P, or (min, argmin over K) b,P each."""
    A, nc, nb, prm = table.n_axial, table.n_capsule, table.n_box, table.params
    parts = []
    if A:
        s = Y[:, :A]
        perp2 = (Y[:, A:2 * A] + pp - s * s).clamp(min=0)
        r, h = prm[:A, 0, None], prm[:A, 1, None]
        if nc:
            sc, hc = s[:, :nc], h[:nc]
            e = sc - torch.maximum(torch.minimum(sc, hc), -hc)
            parts.append(torch.sqrt(perp2[:, :nc] + e * e + _EPS) - r[:nc])
        if A > nc:
            dr = torch.sqrt(perp2[:, nc:] + _EPS) - r[nc:]
            dz = s[:, nc:].abs() - h[nc:]
            parts.append(torch.sqrt(dr.clamp(min=0) ** 2 + dz.clamp(min=0) ** 2 + _EPS) - _EPS ** 0.5
                         + torch.maximum(dr, dz).clamp(max=0))
    if nb:
        q = Y[:, 2 * A:].unflatten(1, (nb, 3)).abs() - prm[A:, :, None]  # b,Kb,3,P
        qx, qy, qz = q.unbind(2)
        out = torch.sqrt(qx.clamp(min=0) ** 2 + qy.clamp(min=0) ** 2 + qz.clamp(min=0) ** 2 + _EPS) - _EPS ** 0.5
        parts.append(out + torch.maximum(torch.maximum(qx, qy), qz).clamp(max=0))
    if not reduce:
        return torch.cat(parts, 1)
    if len(parts) == 1:
        return parts[0].min(1)
    best, arg = parts[0].min(1)
    offset = parts[0].shape[1]
    for d in parts[1:]:
        dm, km = d.min(1)
        closer = dm < best
        best, arg = torch.where(closer, dm, best), torch.where(closer, km + offset, arg)
        offset += d.shape[1]
    return best, arg


def _dense(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, table: PrimitiveTable, reduce: bool, tail):
    """Chunked dense pass: min and argmin over primitives (reduce) or all distances B,P,K."""
    pT = torch.cat((points, torch.ones_like(points[..., :1])), -1).transpose(1, 2).contiguous()  # B,4,P
    pp = (points * points).sum(-1)[:, None, :]  # B,1,P
    W = _linear_weights(R, t, table)
    out_d, out_k = [], []
    for s in range(0, points.shape[0], _CHUNK):
        sl = slice(s, s + _CHUNK)
        res = tail(torch.bmm(W[sl], pT[sl]), pp[sl], table, reduce)
        if reduce:
            out_d.append(res[0])
            out_k.append(res[1])
        else:
            out_d.append(res)
    return (torch.cat(out_d), torch.cat(out_k)) if reduce else torch.cat(out_d).transpose(1, 2)


def _local_gradient(local: torch.Tensor, prm: torch.Tensor, kind: torch.Tensor, table: PrimitiveTable):
    """Unit gradient of each point's distance to its own primitive, in that primitive's frame.

    local: N,3; prm: N,3; kind: N -> N,3. Matches autograd of the exact formulas above (tests
    compare the two), without building their graph for millions of points.
    """
    x, y, z = local.unbind(-1)
    r, h = prm[..., 0], prm[..., 1]
    ez = z - torch.maximum(torch.minimum(z, h), -h)
    v = torch.stack((x, y, ez), -1)
    n = v / torch.sqrt((v * v).sum(-1, keepdim=True) + _EPS)  # capsule
    if table.n_axial > table.n_capsule:
        rho = torch.sqrt(x * x + y * y + _EPS)
        dr, dz = rho - r, z.abs() - h
        a, b = dr.clamp(min=0), dz.clamp(min=0)
        norm = torch.sqrt(a * a + b * b + _EPS)
        inside = (dr <= 0) & (dz <= 0)
        radial = torch.where(inside, (dr > dz).to(x), a / norm)
        axial = torch.where(inside, (dr <= dz).to(x), b / norm)
        n_cyl = torch.stack((x / rho * radial, y / rho * radial, torch.sign(z) * axial), -1)
        n = torch.where((kind == 1)[..., None], n_cyl, n)
    if table.n_box:
        q = local.abs() - prm
        qo = q.clamp(min=0)
        out_norm = torch.sqrt((qo * qo).sum(-1, keepdim=True) + _EPS)
        inside = (q <= 0).all(-1, keepdim=True)
        face = torch.nn.functional.one_hot(q.argmax(-1), 3).to(local)
        n_box = torch.sign(local) * torch.where(inside, face, qo / out_norm)
        n = torch.where((kind == 2)[..., None], n_box, n)
    return n


def _sparse_backward(ctx_needs, points, R, t, table: PrimitiveTable, b, p, k, g):
    """Gradients of sum_i g_i * d(points[b_i, p_i], primitive k_i) w.r.t. points, R and t.

    Only the M listed (hand, point, primitive) triples are visited: the analytic gradient of a
    primitive's distance is R n_local w.r.t. the point, -R n_local w.r.t. t and
    (p - t) n_local^T w.r.t. R (local = R^T (p - t)).
    """
    B, P, _ = points.shape
    K = R.shape[1]
    Rk, rel = R[b, k], points[b, p] - t[b, k]  # M,3,3 and M,3
    local = (rel[:, :, None] * Rk).sum(-2)
    n_local = _local_gradient(local, table.params[k], table.kind[k], table)
    gp = g[:, None] * (Rk @ n_local[..., None])[..., 0]
    grad_points = grad_R = grad_t = None
    if ctx_needs[0]:
        grad_points = points.new_zeros(B, P, 3).index_put_((b, p), gp, accumulate=True)
    if ctx_needs[1] or ctx_needs[2]:
        gR = g[:, None, None] * rel[:, :, None] * n_local[:, None, :]
        acc = points.new_zeros(B * K, 12).index_add_(0, b * K + k, torch.cat((gR.flatten(1), -gp), -1))
        grad_R, grad_t = acc[:, :9].reshape(B, K, 3, 3), acc[:, 9:].reshape(B, K, 3)
    return grad_points, grad_R, grad_t


class _HandSDF(torch.autograd.Function):
    """Distance to the union of primitives, with the gradient of the nearest primitive only.

    The backward pass visits only the points whose incoming gradient is non-zero: for a
    penetration energy relu(-d) that is the few points inside the hand, not all B x P.
    """

    @staticmethod
    def forward(ctx, points, R, t, table, tail):
        d, k = _dense(points, R, t, table, reduce=True, tail=tail)
        ctx.save_for_backward(points, R, t, k)
        ctx.table = table
        return d

    @staticmethod
    def backward(ctx, grad_d):
        points, R, t, k = ctx.saved_tensors
        b, p = torch.nonzero(grad_d, as_tuple=True)
        grads = _sparse_backward(ctx.needs_input_grad, points, R, t, ctx.table, b, p, k[b, p], grad_d[b, p])
        return (*grads, None, None)


def inflated(table: PrimitiveTable, margin: float) -> PrimitiveTable:
    """The same primitives grown by ``margin`` (m): capsule and cylinder radii, box half extents.
    A point within ``margin`` of a capsule (or a cylinder's side, a box's face) is inside the
    grown one by margin minus its distance; at a box's edges and corners the grown box reaches
    a little further than an exact offset surface would."""
    prm, A = table.params.clone(), table.n_axial
    prm[:A, 0] += margin
    prm[A:] += margin
    name = {0: "capsule", 1: "cylinder", 2: "box"}  # PrimitiveTable's codes
    return PrimitiveTable([name[c] for c in table.kind.tolist()], prm)


def bounding_radii(table: PrimitiveTable) -> torch.Tensor:
    """K: the radius about each primitive's centre of a sphere holding the whole primitive."""
    prm, A = table.params, table.n_axial
    r, h = prm[:A, 0], prm[:A, 1]
    axial = torch.where(torch.arange(A, device=prm.device) < table.n_capsule, r + h, torch.sqrt(r * r + h * h))
    return torch.cat((axial, prm[A:].norm(dim=-1)))


def _primitive_sdf_sparse(local: torch.Tensor, prm: torch.Tensor, kind: torch.Tensor) -> torch.Tensor:
    """local: M,n,3 points in the frame of their own primitive (params M,3, kind M) -> M,n."""
    d = local.new_zeros(local.shape[:2])
    for code, fn in ((0, lambda p, q: capsule_sdf(p, q[:, None, 0], q[:, None, 1])),
                     (1, lambda p, q: cylinder_sdf(p, q[:, None, 0], q[:, None, 1])),
                     (2, lambda p, q: box_sdf(p, q[:, None, :]))):
        sel = torch.nonzero(kind == code).squeeze(1)
        if sel.numel():
            d = d.index_copy(0, sel, fn(local.index_select(0, sel), prm.index_select(0, sel)))
    return d


def segment_distance(p1: torch.Tensor, d1: torch.Tensor, p2: torch.Tensor, d2: torch.Tensor) -> torch.Tensor:
    """Distance between the segments p1 + s d1 and p2 + t d2 (s, t in [0, 1]); ...,3 each -> ...

    The clamped closest-point solution (as in Ericson, Real-Time Collision Detection, 5.1.9),
    branch-free: degenerate segments (points) and parallel ones included."""
    r = p1 - p2
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    tiny = 1e-12
    denom = a * e - b * b
    # s from the infinite lines (0 when parallel or when segment 1 is a point), then t from s,
    # then s again from the clamped t.
    s = torch.where(denom > tiny * (a * e).clamp(min=tiny), (b * f - c * e) / denom.clamp(min=tiny), torch.zeros_like(a))
    s = torch.where(a > tiny, s.clamp(0, 1), torch.zeros_like(a))
    t = torch.where(e > tiny, ((b * s + f) / e.clamp(min=tiny)).clamp(0, 1), torch.zeros_like(e))
    s = torch.where(a > tiny, ((b * t - c) / a.clamp(min=tiny)).clamp(0, 1), torch.zeros_like(a))
    return (r + s[..., None] * d1 - t[..., None] * d2).norm(dim=-1)


def core_half_lengths(table: PrimitiveTable) -> torch.Tensor:
    """K: half the length of each primitive's core segment along its local z (0 for boxes)."""
    A, prm = table.n_axial, table.params
    return torch.cat((prm[:A, 1], prm.new_zeros(len(table) - A)))


def lowest_z(R: torch.Tensor, t: torch.Tensor, table: PrimitiveTable) -> torch.Tensor:
    """...,K: the lowest world z of each whole primitive (R ...,K,3,3 and t ...,K,3 its frames),
    exact and differentiable: a capsule's lower cap, a cylinder's lower rim, a box's lowest
    corner. A surface sample set reaches these only by chance (a box's corners and a capsule's
    underside fall between samples)."""
    prm, C, A = table.params, table.n_capsule, table.n_axial
    uz = R[..., 2, 2]  # world z of each primitive's local z axis (the axis of capsules and cylinders)
    cap = t[..., :C, 2] - prm[:C, 1] * uz[..., :C].abs() - prm[:C, 0]
    rim = (1 - uz[..., C:A] ** 2).clamp_min(_EPS).sqrt()  # the rim's drop below the axis end, per radius
    cyl = t[..., C:A, 2] - prm[C:A, 1] * uz[..., C:A].abs() - prm[C:A, 0] * rim
    box = t[..., A:, 2] - (R[..., A:, 2, :].abs() * prm[A:]).sum(-1)
    return torch.cat((cap, cyl, box), -1)


def primitive_segments(R: torch.Tensor, t: torch.Tensor, table: PrimitiveTable):
    """Each primitive's core segment (start ...,K,3 and direction ...,K,3: the axis from -h to
    h for capsules and cylinders, the centre for boxes) and the radius about it that holds the
    whole primitive (K)."""
    A = table.n_axial
    h = core_half_lengths(table)[:, None]
    u = R[..., :, 2]
    radius = torch.cat((table.params[:A, 0], bounding_radii(table)[A:]))
    return t - h * u, 2 * h * u, radius


def pair_penetration(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, table: PrimitiveTable,
                     pairs: torch.Tensor, reach: torch.Tensor) -> torch.Tensor:
    """B: summed depth of each primitive's surface samples inside the primitives it is paired with.

    points: B,K,n,3 (n samples on each of the K primitives, world frame); R B,K,3,3 and t B,K,3
    the primitive frames; pairs: Np,2 (sample primitive a, tested primitive k); reach: K, the
    largest distance of a's samples from a's core segment (``primitive_segments``).

    The same sum as the dense pass over every (sample, primitive) pair allowed by the pairs
    (``primitive_sdf`` then relu(-d), masked), computed sparsely: a sample of a can only be
    inside k when the two core segments are nearer than reach[a] plus k's radius about its
    segment (for two phalanx capsules: when the capsules themselves overlap), and in a hand pose
    few pairs do (fingertips pressed together, the thumb over the palm). Segments rather than
    bounding spheres, which every pair of neighbouring phalanges overlaps, cut the pairs the
    narrow phase visits several-fold. The broad phase is conservative, so the sum is exact.
    The candidates' narrow phase runs without autograd; only the samples found inside (a
    fraction of a percent in synthesis) are evaluated again through autograd, which gives the
    same sum and the same gradient (relu(-d) has none outside) at a fraction of the cost.
    """
    B, K, n, _ = points.shape
    a, k = pairs.unbind(1)
    Rf, tf = R.reshape(B * K, 3, 3), t.reshape(B * K, 3)
    with torch.no_grad():
        start, along, radius = primitive_segments(R, t, table)
        gap = segment_distance(start[:, a], along[:, a], start[:, k], along[:, k]) - (reach[a] + radius[k])[None]
        b, j = torch.nonzero(gap < 1e-6, as_tuple=True)
        ia, ik = b * K + a[j], b * K + k[j]
        local = (points.reshape(B * K, n, 3).index_select(0, ia) - tf.index_select(0, ik)[:, None]) @ Rf.index_select(0, ik)
        c, s = torch.nonzero(_primitive_sdf_sparse(local, table.params[k[j]], table.kind[k[j]]) < 0, as_tuple=True)
    ia, ik, kk = ia[c], ik[c], k[j[c]]
    pts = points.reshape(B * K * n, 3).index_select(0, ia * n + s)
    local = ((pts - tf.index_select(0, ik))[:, None] @ Rf.index_select(0, ik))
    d = _primitive_sdf_sparse(local, table.params[kk], table.kind[kk])[:, 0]
    return points.new_zeros(B).index_add(0, b[c], torch.relu(-d))


def hand_sdf(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, table: PrimitiveTable,
             tail=_dense_tail) -> torch.Tensor:
    """Signed distance from points (B,P,3) to the union of primitives (R B,K,3,3, t B,K,3) -> B,P.

    Differentiable in points, R and t (first order). The gradient is the nearest primitive's.
    """
    needs_grad = torch.is_grad_enabled() and (points.requires_grad or R.requires_grad or t.requires_grad)
    if not needs_grad:
        return _dense(points, R, t, table, reduce=True, tail=tail)[0]
    return _HandSDF.apply(points, R, t, table, tail)


def primitive_sdf(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, table: PrimitiveTable) -> torch.Tensor:
    """Signed distance of every point to every primitive -> B,P,K (differentiable)."""
    return _dense(points, R, t, table, reduce=False, tail=_dense_tail)


def depth_inside(points: torch.Tensor, R: torch.Tensor, t: torch.Tensor, table: PrimitiveTable) -> torch.Tensor:
    """B: summed depth of the points (B,P,3, or P,3 shared by all hands) inside the union of
    primitives (R B,K,3,3, t B,K,3), sum relu(-hand_sdf): its value and gradient, for less.

    A point can only be inside primitive k when it lies within k's bounding sphere; in a grasp
    a few percent of the (point, primitive) pairs do, so the broad phase (one GEMM for the
    squared centre distances) leaves a short list. Its exact distances are taken without
    autograd, each inside point keeps its deepest primitive (the union's distance is the
    minimum, its gradient the argmin's), and only those are evaluated again through autograd.
    """
    B, K = t.shape[:2]
    shared = points.dim() == 2
    P = points.shape[-2]
    flat_pts = points if shared else points.reshape(-1, 3)
    Rf, tf = R.reshape(-1, 3, 3), t.reshape(-1, 3)

    def local(b, k, p):  # M points in the frames of their primitives, M,1,3
        bk = b * K + k
        pts = flat_pts.index_select(0, p if shared else b * P + p)
        return (pts - tf.index_select(0, bk))[:, None] @ Rf.index_select(0, bk)

    with torch.no_grad():
        # r^2 - |p - c|^2 = [2c, -1, r^2 - |c|^2] . [p, |p|^2, 1]: one GEMM gives it for every
        # (hand, primitive, point), B,K,P, with nothing else of that size written.
        r2 = bounding_radii(table) ** 2 + 1e-9
        ca = torch.cat((2 * t, -torch.ones_like(t[..., :1]), (r2 - (t * t).sum(-1))[..., None]), -1)  # B,K,5
        pa = torch.cat((points, (points * points).sum(-1, keepdim=True), torch.ones_like(points[..., :1])), -1)
        near = (ca @ pa.transpose(-1, -2) if shared else torch.bmm(ca, pa.transpose(1, 2))) >= 0
        b, k, p = torch.nonzero(near, as_tuple=True)
        d = _primitive_sdf_sparse(local(b, k, p), table.params[k], table.kind[k])[:, 0]
        inside = torch.nonzero(d < 0).squeeze(1)
        b, k, p, d = b[inside], k[inside], p[inside], d[inside]
        # Keep each point's deepest primitive: sort by depth, then (stably) by point.
        order = torch.sort(d, stable=True).indices
        key, o2 = torch.sort((b * P + p)[order], stable=True)
        order = order[o2]
        first = torch.ones_like(key, dtype=torch.bool)
        first[1:] = key[1:] != key[:-1]
        b, k, p = b[order[first]], k[order[first]], p[order[first]]
    d = _primitive_sdf_sparse(local(b, k, p), table.params[k], table.kind[k])[:, 0]
    return t.new_zeros(B).index_add(0, b, torch.relu(-d))
