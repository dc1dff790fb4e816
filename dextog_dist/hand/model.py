"""HandModel: batched, differentiable kinematics and geometry of one hand.

Built from a HandSpec, it holds only constants (the kinematic chain, the fixed point sets, the
collision primitives). Every method is a pure function of its tensor arguments:

    lp     = hand.link_poses(pose)                 # LinkPoses: R B,L,3,3 and t B,L,3, object frame
    cloud  = hand.surface_points(lp)               # B,N2,3
    tips, pads = hand.fingertips(lp)               # B,F,3 each
    d      = hand.signed_distance(points, lp)      # B,P (negative inside the hand)
    e      = hand.self_penetration(lp)             # B

Forward kinematics runs over pytorch-kinematics' chain of the URDF the spec resolves to (the
same file SAPIEN and ManiSkill load), batched by tree level (``kinematics.LevelFK``).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import torch

from tensordict import tensorclass

from dextog_dist.pose import GraspPose, PoseNormalizer
from dextog_dist.hand import geometry
from dextog_dist.hand.assets import HandAsset, hand_asset
from dextog_dist.hand.kinematics import LevelFK
from dextog_dist.hand.primitives import (PrimitiveTable, _dense_tail, core_half_lengths, depth_inside, hand_sdf,
                                         lowest_z, pair_penetration, primitive_sdf, primitives_from_collisions)
from dextog_dist.hand.spec import HandSpec, load_spec
from dextog_dist.urdf import read_urdf

# Self-collision: a point deeper than this inside another link's primitive at the reference pose
# marks the pair as structurally overlapping (e.g. the Shadow thumb base inside the palm box).
_REST_OVERLAP = 1e-4


@tensorclass
class LinkPoses:
    """Poses of all links of a batch of hands: R B,L,3,3 and t B,L,3 (object frame)."""

    R: torch.Tensor
    t: torch.Tensor

    def matrix(self) -> torch.Tensor:
        """B,L,4,4 homogeneous transforms."""
        T = torch.zeros(*self.R.shape[:-2], 4, 4, dtype=self.R.dtype, device=self.R.device)
        T[..., :3, :3] = self.R
        T[..., :3, 3] = self.t
        T[..., 3, 3] = 1.0
        return T


class HandModel:
    def __init__(self, spec: HandSpec, n_surface_points: int = 1024, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float32, self_collision_points: int = 32, seed: int = 0,
                 compile_sdf: bool = False):
        import pytorch_kinematics as pk

        if n_surface_points <= 0:
            raise ValueError(f"n_surface_points must be positive, got {n_surface_points}")
        self.spec = spec
        self.asset: HandAsset = hand_asset(spec)
        tree = read_urdf(self.asset.urdf)
        spec.check_against(set(tree.links), set(tree.joints))
        self.device, self.dtype = torch.device(device), dtype
        t = functools.partial(torch.as_tensor, device=self.device, dtype=dtype)

        self.chain = pk.build_chain_from_urdf(self.asset.urdf_novisual.read_text()).to(dtype=dtype, device=self.device)
        chain_joints = self.chain.get_joint_parameter_names()
        if set(chain_joints) != set(tree.joints):
            raise RuntimeError(f"pytorch-kinematics sees joints {chain_joints}, the URDF has {sorted(tree.joints)}")
        self.joint_names: tuple[str, ...] = spec.grasp_joints
        self._grasp_slots = torch.tensor([chain_joints.index(j) for j in self.joint_names], device=self.device)
        self._chain_q0 = torch.zeros(len(chain_joints), device=self.device, dtype=dtype)
        for j, v in spec.fixed_joints.items():
            self._chain_q0[chain_joints.index(j)] = v
        lo, hi = self.chain.get_joint_limits()
        self.joint_lower = t(np.asarray(lo))[self._grasp_slots]
        self.joint_upper = t(np.asarray(hi))[self._grasp_slots]

        # Links in URDF order; FK is computed for all of them.
        self.link_names: tuple[str, ...] = tree.links
        self.visuals = tree.visuals  # URDF visual geometry, for pictures
        self.link_parent = tree.parent
        self._fk = LevelFK(self.chain, self.link_names)
        L = list(self.link_names)

        pts, lidx = geometry.surface_cloud(tree.visuals, L, n_surface_points, seed)
        self.surface_local = t(pts)  # N2,3 in link frames
        self.surface_link = torch.as_tensor(lidx, device=self.device)
        self._surface_groups = [(int(l), slice(int(s), int(e))) for l, s, e in _runs(lidx)]

        prims = primitives_from_collisions(tree.collisions, spec.mesh_collision)
        self.primitives = [prims[i] for i in PrimitiveTable.order([p.kind for p in prims])]
        self.prim_link = torch.tensor([L.index(p.link) for p in self.primitives], device=self.device)
        origin = t(np.stack([p.origin for p in self.primitives]))
        self.prim_R, self.prim_t = origin[:, :3, :3].contiguous(), origin[:, :3, 3].contiguous()
        self.prim_table = PrimitiveTable([p.kind for p in self.primitives],
                                         t(np.array([p.params for p in self.primitives])))
        # Optional: fuse the elementwise tail of the dense distance pass with torch.compile
        # (needs a C++ compiler; ~2x faster, a few seconds of compilation per process).
        self._sdf_tail = torch.compile(_dense_tail) if compile_sdf else _dense_tail

        roles = spec.finger_roles
        self.finger_roles = roles
        self.tip_link = torch.tensor([L.index(spec.fingers[r].link) for r in roles], device=self.device)
        self.tip_local = t([spec.fingers[r].tip for r in roles])
        n = t([spec.fingers[r].normal for r in roles])
        self.pad_normal_local = n / n.norm(dim=-1, keepdim=True)
        self.palm_link = L.index(spec.palm_link)
        self.palm_centre_local = t(spec.palm_centre)
        pn = t(spec.palm_normal)
        self.palm_normal_local = pn / pn.norm()

        ref = self.link_poses(self.reference_pose(1))
        # Root-frame unit direction from the palm centre towards the finger tips at the reference
        # pose, in the palm plane (Shadow: about +z): where a grasp's fingers point.
        tips, _ = self.fingertips(ref)
        pc, pnr = self.palm(ref)
        others = [i for i, r in enumerate(roles) if r != "thumb"] or list(range(len(roles)))
        fd = tips[0, others].mean(0) - pc[0]
        fd = fd - (fd @ pnr[0]) * pnr[0]
        self.finger_direction_local = fd / fd.norm()

        def exposed_on(k: int):
            def exposed(p_local: np.ndarray) -> np.ndarray:
                p = self.points_on_links(t(p_local), torch.full((len(p_local),), k, device=self.device), ref)
                return (self.signed_distance(p, ref)[0] > -1e-5).cpu().numpy()
            return exposed

        cps, cns, clinks = [], [], []
        for link, c in spec.contact_links.items():
            p, nn = geometry.contact_candidates(self.primitives, link, c.n, c.normal, c.min_cos, seed,
                                                exposed=exposed_on(L.index(link)))
            cps.append(p), cns.append(nn), clinks.append(np.full(c.n, L.index(link)))
        self.contact_local = t(np.concatenate(cps))
        self.contact_normal_local = t(np.concatenate(cns))
        self.contact_link = torch.as_tensor(np.concatenate(clinks), device=self.device)

        sp, _, sprim = geometry.primitive_samples(self.primitives, self_collision_points, seed)
        self.selfcol_local = t(sp)
        self.selfcol_link = self.prim_link[torch.as_tensor(sprim, device=self.device)]
        self.selfcol_mask = self._self_collision_mask()
        # The same test as (primitive a's samples, primitive k) pairs for the sparse pass
        # (primitives.pair_penetration): the mask is a property of the two links, so it is
        # constant over a primitive's samples.
        K, n = len(self.primitives), self_collision_points
        by_prim = self.selfcol_mask.reshape(K, n, K)
        if not (by_prim == by_prim[:, :1]).all():
            raise AssertionError("self-collision mask differs between samples of one primitive")
        self.selfcol_pairs = torch.nonzero(by_prim[:, 0])  # Np,2: (a, k)
        self._selfcol_by_prim = self.selfcol_local.reshape(K, n, 3)
        # Largest distance of each primitive's samples from its core segment (pair_penetration).
        local = (self._selfcol_by_prim - self.prim_t[:, None]) @ self.prim_R  # K,n,3 in the primitive frame
        h = core_half_lengths(self.prim_table)[:, None]
        z = local[..., 2]
        self.selfcol_reach = torch.sqrt(local[..., 0] ** 2 + local[..., 1] ** 2
                                        + (z - torch.maximum(torch.minimum(z, h), -h)) ** 2).amax(-1)  # K

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_name(cls, name: str | Path, **kw) -> HandModel:
        return cls(load_spec(name), **kw)

    @classmethod
    def from_config(cls, cfg, **kw) -> HandModel:
        """From a ``config.HandConfig`` section."""
        return cls(load_spec(cfg.name), n_surface_points=cfg.n_surface_points, compile_sdf=cfg.compile_sdf, **kw)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def normalizer(self, trans_scale: float, rot_scale: float = 1.0) -> PoseNormalizer:
        return PoseNormalizer(self.joint_lower, self.joint_upper, trans_scale, rot_scale)

    def _collision_ancestor(self, link: str) -> str | None:
        has = {p.link for p in self.primitives}
        p = self.link_parent[link]
        while p is not None and p not in has:
            p = self.link_parent[p]
        return p

    def _self_collision_mask(self) -> torch.Tensor:
        """Q,K: True where point q may legitimately be tested against primitive k."""
        L = list(self.link_names)
        Lp = len(L)
        ok = torch.ones(Lp, Lp, dtype=torch.bool, device=self.device)
        ok.fill_diagonal_(False)
        for p in {p.link for p in self.primitives}:
            a = self._collision_ancestor(p)
            if a is not None:
                ok[L.index(p), L.index(a)] = ok[L.index(a), L.index(p)] = False
        for a, b in self.spec.self_collision_ignore:
            ok[L.index(a), L.index(b)] = ok[L.index(b), L.index(a)] = False
        mask = ok[self.selfcol_link][:, self.prim_link]  # Q,K
        # Pairs that already overlap at the reference pose are part of the hand's build.
        lp = self.link_poses(self.reference_pose(1))
        d = primitive_sdf(self.points_on_links(self.selfcol_local, self.selfcol_link, lp),
                          *self.primitive_frames(lp), self.prim_table)[0]
        overlap = (d < -_REST_OVERLAP) & mask
        for q, k in overlap.nonzero().tolist():
            a, b = int(self.selfcol_link[q]), int(self.prim_link[k])
            ok[a, b] = ok[b, a] = False
        return ok[self.selfcol_link][:, self.prim_link]

    # ------------------------------------------------------------------ poses
    def reference_pose(self, n: int = 1) -> GraspPose:
        """Identity wrist at the origin, joints at 0 clamped into their limits (the open hand)."""
        q = torch.zeros(n, self.num_joints, device=self.device, dtype=self.dtype)
        q = torch.maximum(torch.minimum(q, self.joint_upper), self.joint_lower)
        rot6d = torch.tensor([1.0, 0, 0, 0, 1, 0], device=self.device, dtype=self.dtype).expand(n, 6).clone()
        return GraspPose(trans=torch.zeros(n, 3, device=self.device, dtype=self.dtype), rot6d=rot6d, qpos=q,
                         batch_size=[n])

    def named_pose(self, name: str, n: int = 1) -> GraspPose:
        """A spec's named joint configuration (clamped into limits) at the reference wrist."""
        if name not in self.spec.named_poses:
            raise KeyError(f"hand {self.spec.name!r} has no named pose {name!r}; known: {sorted(self.spec.named_poses)}")
        pose = self.reference_pose(n)
        q = pose.qpos.clone()
        for j, v in self.spec.named_poses[name].items():
            q[:, self.joint_names.index(j)] = v
        pose.qpos = torch.maximum(torch.minimum(q, self.joint_upper), self.joint_lower)
        return pose

    def chain_q(self, qpos: torch.Tensor) -> torch.Tensor:
        """B,J grasp joints -> B,n_chain: the chain's joint vector with fixed joints filled in."""
        q = self._chain_q0.expand(qpos.shape[0], -1).clone()
        return q.index_copy(1, self._grasp_slots, qpos)

    def link_poses(self, pose: GraspPose) -> LinkPoses:
        """Every link's pose in the object frame (link order: ``link_names``)."""
        if pose.qpos.shape[-1] != self.num_joints:
            raise ValueError(f"pose has {pose.qpos.shape[-1]} joints, hand {self.spec.name!r} has {self.num_joints}")
        R, t = self._fk(self.chain_q(pose.qpos), pose.rotation(), pose.trans)
        return LinkPoses(R=R, t=t, batch_size=[R.shape[0]])

    # ------------------------------------------------------------------ points on the hand
    @staticmethod
    def points_on_links(local: torch.Tensor, link: torch.Tensor, lp: LinkPoses) -> torch.Tensor:
        """local: P,3 points fixed to links ``link`` (P) -> B,P,3 in the object frame."""
        # index_select, not lp.R[:, link]: its backward is an index_add, several times faster
        # than the accumulating index_put that advanced indexing's backward runs.
        R, t = lp.R.index_select(1, link), lp.t.index_select(1, link)
        return (R @ local[None, :, :, None])[..., 0] + t

    def surface_points(self, lp: LinkPoses) -> torch.Tensor:
        """B,N2,3: the fixed surface cloud placed by FK (link-grouped, so no per-point gather)."""
        parts = [self.surface_local[s] @ lp.R[:, l].transpose(1, 2) + lp.t[:, l, None] for l, s in self._surface_groups]
        return torch.cat(parts, dim=1)

    @staticmethod
    def oriented_points_on_links(local: torch.Tensor, normal: torch.Tensor, link: torch.Tensor,
                                 lp: LinkPoses) -> tuple[torch.Tensor, torch.Tensor]:
        """Points (P,3) with directions (P,3) fixed to links (P) -> both B,P,3 in the object frame."""
        R = lp.R.index_select(1, link)
        return (R @ local[None, :, :, None])[..., 0] + lp.t.index_select(1, link), (R @ normal[None, :, :, None])[..., 0]

    def fingertips(self, lp: LinkPoses) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (tip points B,F,3, pad normals B,F,3), F in ``finger_roles`` order."""
        return self.oriented_points_on_links(self.tip_local, self.pad_normal_local, self.tip_link, lp)

    def palm(self, lp: LinkPoses) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (palm centre B,3, palm normal B,3)."""
        R = lp.R[:, self.palm_link]
        return R @ self.palm_centre_local + lp.t[:, self.palm_link], R @ self.palm_normal_local

    def contact_points(self, lp: LinkPoses) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (contact candidates B,C,3, outward normals B,C,3)."""
        return self.oriented_points_on_links(self.contact_local, self.contact_normal_local, self.contact_link, lp)

    # ------------------------------------------------------------------ collision geometry
    def primitive_frames(self, lp: LinkPoses) -> tuple[torch.Tensor, torch.Tensor]:
        """World pose of every collision primitive: (R B,K,3,3, t B,K,3)."""
        R = lp.R.index_select(1, self.prim_link)
        return R @ self.prim_R, (R @ self.prim_t[..., None])[..., 0] + lp.t.index_select(1, self.prim_link)

    def signed_distance(self, points: torch.Tensor, lp: LinkPoses) -> torch.Tensor:
        """points: B,P,3 (or P,3 shared by all hands) -> B,P signed distance to the hand (m)."""
        if points.dim() == 2:
            points = points.expand(lp.batch_size[0], -1, -1)
        return hand_sdf(points, *self.primitive_frames(lp), self.prim_table, tail=self._sdf_tail)

    def depth_inside(self, points: torch.Tensor, lp: LinkPoses) -> torch.Tensor:
        """points: B,P,3 (or P,3 shared) -> B: summed depth (m) of the points inside the hand,
        = grasp.energies.object_in_hand(signed_distance(points, lp)) with its gradient, computed
        on the few points near a primitive only (``primitives.depth_inside``)."""
        return depth_inside(points, *self.primitive_frames(lp), self.prim_table)

    def lowest_z(self, lp: LinkPoses) -> torch.Tensor:
        """B,K: the exact lowest world z of each collision primitive (``primitives.lowest_z``),
        what the table terms of synthesis and refinement read."""
        return lowest_z(*self.primitive_frames(lp), self.prim_table)

    def collision_points(self, lp: LinkPoses) -> torch.Tensor:
        """B,Q,3: the collision-surface samples (``selfcol_local``, grouped by primitive) placed
        by FK. Same values as points_on_links(selfcol_local, selfcol_link, lp), as one small
        matmul per (hand, primitive) instead of one 3x3 product per point: its backward
        accumulates into B x K rotations, not B x Q (several times faster)."""
        R = lp.R.index_select(1, self.prim_link)  # B,K,3,3
        t = lp.t.index_select(1, self.prim_link)  # B,K,3
        return (self._selfcol_by_prim @ R.transpose(-1, -2) + t[:, :, None]).flatten(1, 2)

    def self_penetration(self, lp: LinkPoses, points: torch.Tensor | None = None) -> torch.Tensor:
        """B: summed depth (m) of each link's collision-surface samples inside other links'
        primitives, over non-adjacent pairs that do not overlap at the reference pose.
        ``points``: collision_points(lp) when the caller has them already."""
        pts = self.collision_points(lp) if points is None else points
        K = len(self.primitives)
        return pair_penetration(pts.unflatten(1, (K, -1)), *self.primitive_frames(lp), self.prim_table,
                                self.selfcol_pairs, self.selfcol_reach)


def _runs(idx: np.ndarray):
    """(value, start, end) of each run of equal values in a sorted array."""
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    ends = np.r_[starts[1:], len(idx)]
    return [(idx[s], s, e) for s, e in zip(starts, ends)]
