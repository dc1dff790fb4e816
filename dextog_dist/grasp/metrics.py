"""Grasp metrics every later table uses: Q1, penetration depth, collision-free rate, diversity.

Q1 protocol (Ferrari-Canny epsilon, UniDexGrasp's evaluation settings: mu 1, 8 cone edges,
torques times 10 (a 0.1 m length), 1 cm contact threshold with one contact per link, 0.5 cm
penetration gate; the DexTOG paper's Q1 figures come from the same protocol):
* contacts: for every hand link, the point of its collision surface nearest the object; a link
  whose nearest point is within ``contact_cm`` (1 cm) of the object makes a contact, placed on
  the object surface (p - d grad d) with the inward object normal (-grad d);
* each contact is a friction cone of coefficient ``friction`` (1.0) approximated by
  ``cone_edges`` (8) unit-normal-force edges; the wrench of an edge f at contact c is
  (f, (c - o) x f / L) with o the object's bounding-box centre and L = ``torque_length_m``
  (0.1 m; None: the object's bounding radius, a scale-free variant);
* Q1 is the distance from the origin to the boundary of the convex hull of all edge wrenches
  (scipy ConvexHull), capped at 1 as UniDexGrasp does, 0 when the hull does not contain the
  origin strictly, is degenerate, or when the grasp penetrates the object by more than
  ``max_penetration_cm`` (0.5 cm).
Friction 0.1 with L = the bounding radius, an earlier choice, scored nearly every grasp 0: its
cones are too narrow for a few pad contacts to close
(docs/experiments/code-config-synthesis.md#e-q1-protocol).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Q1Config:
    friction: float = 1.0
    cone_edges: int = 8
    torque_length_m: float | None = 0.1
    contact_cm: float = 1.0
    max_penetration_cm: float = 0.5


def friction_cone_wrenches(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, torque_length: float,
                           friction: float, edges: int) -> np.ndarray:
    """C contacts (points, inward unit normals) -> C*edges 6-D wrenches of the cone edges."""
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    a = 2 * np.pi * np.arange(edges) / edges
    f = n[:, None] + friction * (np.cos(a)[None, :, None] * t1[:, None] + np.sin(a)[None, :, None] * t2[:, None])
    torque = np.cross((points - centre)[:, None], f) / torque_length
    return np.concatenate((f, torque), -1).reshape(-1, 6)


def q1_from_wrenches(w: np.ndarray) -> float:
    """Distance from the origin to the hull of the wrenches; 0 if the origin is not inside."""
    from scipy.spatial import ConvexHull, QhullError

    if len(w) < 7:
        return 0.0
    try:
        hull = ConvexHull(w)
    except (QhullError, ValueError):  # degenerate: the wrenches span less than 6 dimensions
        return 0.0
    offsets = hull.equations[:, -1]  # n.x + offset <= 0 inside, unit normals
    return min(float(-offsets.max()), 1.0) if (offsets < 0).all() else 0.0


def q1(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, torque_length: float,
       cfg: Q1Config = Q1Config()) -> float:
    if len(points) == 0:
        return 0.0
    return q1_from_wrenches(friction_cone_wrenches(np.asarray(points, float), np.asarray(normals, float),
                                                   np.asarray(centre, float), torque_length, cfg.friction,
                                                   cfg.cone_edges))


def object_frame_info(obj) -> tuple[np.ndarray, float]:
    """(bounding-box centre, bounding radius) of an object at rest: the torque reference."""
    pts, _ = obj.surface_points(0.0, 4096, seed=0)
    p = pts[0].double().numpy()
    lo, hi = p.min(0), p.max(0)
    return (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)


def penetration_depth_cm(hand, lp, obj, object_q, object_points: torch.Tensor | None = None,
                         n_object_points: int = 2048) -> torch.Tensor:
    """B: the larger of the deepest object point inside the hand and the deepest hand
    collision-surface point inside the object, in centimetres."""
    B = lp.batch_size[0]
    q = obj.joint_states(object_q, B)
    with torch.no_grad():
        if object_points is None:
            # One cloud for the whole batch when every grasp sees the same articulation (the
            # usual case): B copies of it cost more to place than the distances that follow.
            same = bool((q == q[:1]).all())
            object_points, _ = obj.surface_points(q[:1] if same else q, n_object_points)
            if same:
                object_points = object_points[0]
        obj_in_hand = torch.relu(-hand.signed_distance(object_points, lp)).amax(-1)
        hand_pts = hand.collision_points(lp)
        hand_in_obj = torch.relu(-obj.signed_distance(hand_pts, q, cutoff=0.0)).amax(-1)
    return 100 * torch.maximum(obj_in_hand, hand_in_obj)


def contacts(hand, lp, obj, object_q, contact_cm: float = 1.0):
    """Per grasp: the contact points on the object and inward normals (lists of C_i,3 arrays)."""
    B = lp.batch_size[0]
    q = obj.joint_states(object_q, B)
    with torch.enable_grad():  # the normals are SDF gradients, also when the caller is in no_grad
        pts = hand.collision_points(lp).detach().requires_grad_(True)
        d = obj.signed_distance(pts, q)
        (grad,) = torch.autograd.grad(d.sum(), pts)
    grad = torch.nn.functional.normalize(grad, dim=-1)
    d = d.detach()
    out = []
    for b in range(B):
        cp, cn = [], []
        for link in torch.unique(hand.selfcol_link).tolist():
            idx = torch.nonzero(hand.selfcol_link == link).squeeze(1)
            k = idx[torch.argmin(d[b, idx])]
            if d[b, k] <= contact_cm * 1e-2:
                cp.append((pts[b, k] - d[b, k] * grad[b, k]).detach().double().numpy())
                cn.append((-grad[b, k]).double().numpy())
        out.append((np.array(cp).reshape(-1, 3), np.array(cn).reshape(-1, 3)))
    return out


def grasp_q1(hand, lp, obj, object_q, cfg: Q1Config = Q1Config(), penetration_cm: torch.Tensor | None = None) -> torch.Tensor:
    """B: Q1 of each grasp under the protocol above."""
    if penetration_cm is None:
        penetration_cm = penetration_depth_cm(hand, lp, obj, object_q)
    centre, radius = object_frame_info(obj)
    length = radius if cfg.torque_length_m is None else cfg.torque_length_m
    out = []
    for (cp, cn), pen in zip(contacts(hand, lp, obj, object_q, cfg.contact_cm), penetration_cm.tolist()):
        out.append(0.0 if pen > cfg.max_penetration_cm else q1(cp, cn, centre, length, cfg))
    return torch.tensor(out)


COLLISION_FREE_CM = 0.5  # a grasp is collision-free under this penetration (eta_f, the kept-grasp filters)


def collision_free_rate(penetration_cm: torch.Tensor, threshold_cm: float = COLLISION_FREE_CM) -> float:
    """eta_f: the share of grasps whose penetration is under the threshold (the paper's ablation)."""
    return float((penetration_cm < threshold_cm).float().mean()) if penetration_cm.numel() else float("nan")


def diversity(qpos: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> dict[str, float]:
    """The paper's bootstrapping figures: joints normalised to [0, 1] by their limits, then the
    mean per-joint variance and the mean per-joint range (max - min)."""
    u = (qpos - lower) / (upper - lower)
    if len(u) < 2:
        return {"mean_variance": 0.0, "mean_range": 0.0, "count": len(u)}
    return {"mean_variance": float(u.var(0, unbiased=False).mean()),
            "mean_range": float((u.amax(0) - u.amin(0)).mean()), "count": len(u)}
