"""ObjectModel: an articulated object folder (generated or imported) as batched torch geometry.

    obj = ObjectModel.load(folder)
    R, t = obj.link_poses(q)                   # B,L,3,3 and B,L,3 at joint states q (B)
    pts, nrm = obj.surface_points(q, n=2048)   # B,N1,3 full cloud (fixed sample per seed)
    pts = obj.partial_points(q, view, n=2048)  # single-view cloud, seen from direction `view`
    d = obj.signed_distance(points, q)         # B,P (negative inside), differentiable in points
    lab = obj.label_points("top_surface", q)   # B,M,3 labelled surface samples (and normals)

Objects have one movable joint between the base and one child link (every DexTOG task).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dextog_dist.objects.blueprint import BASE
from dextog_dist.objects.sdf import LinkSDF, convex_planes, inside_convex, link_sdf
from dextog_dist.objects.validate import ObjectAssetError, validate_object_folder


@dataclass(frozen=True)
class JointInfo:
    name: str
    type: str  # revolute | prismatic
    child: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    q_one: float
    stiffness: float | None = None  # the return spring parts.json states (None: not stated)


def _axis_angle(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    x, y, z = axis
    K = torch.stack([torch.zeros_like(x), -z, y, z, torch.zeros_like(x), -x, -y, x, torch.zeros_like(x)]).view(3, 3)
    s, c = torch.sin(angle)[:, None, None], torch.cos(angle)[:, None, None]
    return torch.eye(3, dtype=axis.dtype, device=axis.device) + s * K + (1 - c) * (K @ K)


class ObjectModel:
    def __init__(self, folder: Path, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                 seed: int = 0):
        import trimesh

        self.folder = Path(folder)
        asset = validate_object_folder(self.folder)
        self.parts_doc = asset.parts
        self.id, self.family = asset.parts["id"], asset.parts.get("family", "external")
        self.mass_kg = float(asset.parts["mass_kg"])
        j = asset.parts["joint"]
        self.joint = JointInfo(j["name"], j["type"], j["child"], tuple(j["origin"]), tuple(j["axis"]),
                               float(j["lower"]), float(j["upper"]), float(j["q_one"]),
                               None if j.get("stiffness") is None else float(j["stiffness"]))
        self.device, self.dtype = torch.device(device), dtype
        self.links = (BASE, self.joint.child)
        self.urdf, self.urdf_novisual = asset.urdf, asset.urdf_novisual
        self.pieces = {l: [trimesh.load(p, force="mesh") for p in asset.collisions[l]] for l in self.links}
        self.visuals = {l: [trimesh.load(p, force="mesh") for p in asset.visuals.get(l, [])] for l in self.links}
        # Clouds come from what the simulator collides with, the convex pieces, skipping surface
        # buried inside another piece: so the cloud, the SDF and the penetration measured on them
        # agree. Generated objects' visual meshes are those pieces (same samples as before);
        # an imported visual mesh may sit millimetres inside its looser hulls, so it is not used.
        self._cloud_from_visuals = bool(asset.parts.get("generator_version"))
        self._sdf: dict[str, LinkSDF] | None = None
        self._clouds: dict[tuple[int, int], tuple] = {}  # (n, seed) -> link-frame samples
        self.seed = seed
        t = lambda x: torch.as_tensor(np.asarray(x), device=self.device, dtype=dtype)  # noqa: E731
        self._axis = t(self.joint.axis)
        self._origin = t(self.joint.origin)
        self.labels = {name: (self.links.index(lab["link"]), t(lab["points"]), t(lab["normals"]), t(lab["mean_normal"]))
                       for name, lab in asset.parts["parts"].items()}
        self.label_positions = {name: (self.links.index(p["link"]), t(p["position"]))
                                for name, p in asset.parts.get("points", {}).items()}

    def seed_in(self, seeds_by_family: dict[str, tuple[int, ...]]) -> bool:
        """Whether this generated object's seed is listed for its family (False if imported)."""
        seed = self.parts_doc.get("seed")
        return seed is not None and seed in seeds_by_family.get(self.family, ())

    @classmethod
    def load(cls, folder, **kw) -> ObjectModel:
        return cls(Path(folder), **kw)

    @classmethod
    def generated(cls, family: str, seed: int, **kw) -> ObjectModel:
        from dextog_dist.objects.export import generated_object

        return cls(generated_object(family, seed), **kw)

    # ------------------------------------------------------------------ joint
    def theta(self, q: torch.Tensor) -> torch.Tensor:
        """Normalised joint value in [0, 1] (the paper's theta)."""
        return (q / self.joint.q_one).clamp(0, 1)

    def q_of_theta(self, theta: torch.Tensor | float) -> torch.Tensor:
        return torch.as_tensor(theta, device=self.device, dtype=self.dtype) * self.joint.q_one

    def joint_states(self, q, batch: int | None = None) -> torch.Tensor:
        """A scalar or B joint values -> a B tensor (a scalar broadcast to ``batch`` rows), checked finite."""
        q = torch.as_tensor(q, device=self.device, dtype=self.dtype)
        q = q.reshape(-1) if q.dim() else q.reshape(1)
        if batch is not None and q.numel() == 1:
            q = q.expand(batch)
        if not torch.isfinite(q).all():
            raise ValueError(f"{self.id}: non-finite joint state")
        return q

    def link_poses(self, q) -> tuple[torch.Tensor, torch.Tensor]:
        """q: B joint states -> (R B,2,3,3, t B,2,3): base and child link poses in the base frame.

        Positive q turns (revolute) or slides (prismatic) the child along the joint axis, about
        the joint origin; the child link frame is the joint frame (no fixed rotation).
        """
        q = self.joint_states(q)
        B = q.shape[0]
        eye = torch.eye(3, device=self.device, dtype=self.dtype).expand(B, 3, 3)
        if self.joint.type == "revolute":
            Rc, tc = _axis_angle(self._axis, q), self._origin.expand(B, 3)
        else:
            Rc, tc = eye, self._origin + q[:, None] * self._axis
        return torch.stack((eye, Rc), 1), torch.stack((torch.zeros_like(tc), tc), 1)

    def joint_motion(self, points: torch.Tensor) -> torch.Tensor:
        """...,3 unit directions in which the child link's material at ``points`` (base frame, at
        rest) moves as q grows: the joint axis for a slider, axis x (point - origin) for a hinge
        (zero on the hinge axis itself). The way to push a button or trigger at a contact."""
        axis = self._axis.to(points)
        if self.joint.type != "revolute":
            return axis.expand_as(points).clone()
        v = torch.cross(axis.expand_as(points), points - self._origin.to(points), dim=-1)
        return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)

    def on_moving_part(self, points: torch.Tensor, q=0.0) -> torch.Tensor:
        """points: B,P,3 (base frame) at joint states q -> B,P bool: nearer the moving link's
        surface than the base's (what a fingertip there would push: the part or the body)."""
        base, child = (self.sdf_grids()[l] for l in self.links)
        with torch.no_grad():
            local = self._child_local(points, q)
            return child(local.reshape(-1, 3)).view(points.shape[:2]) < base(points.reshape(-1, 3)).view(points.shape[:2])

    def _child_local(self, points: torch.Tensor, q) -> torch.Tensor:
        """B,P,3 base-frame points (checked) -> the same points in the moving link's frame at joint
        states q (B or scalar)."""
        if points.dim() != 3 or points.shape[-1] != 3:
            raise ValueError(f"points must be B,P,3, got {tuple(points.shape)}")
        R, t = self.link_poses(self.joint_states(q, points.shape[0]))
        return (points - t[:, 1, None]) @ R[:, 1]  # R^T (p - t) for row vectors

    def _place(self, local: torch.Tensor, link: torch.Tensor, q, normals: torch.Tensor | None = None):
        """Points fixed to links (P,3 in link frames, link indices P) -> B,P,3 at joint states q."""
        R, t = self.link_poses(q)
        Rl, tl = R[:, link], t[:, link]
        pts = (Rl @ local[None, :, :, None])[..., 0] + tl
        if normals is None:
            return pts
        return pts, (Rl @ normals[None, :, :, None])[..., 0]

    def _to_link_frame(self, rest: torch.Tensor, link: int) -> torch.Tensor:
        """Base-frame rest coordinates (q = 0) of a child-link feature -> child link frame."""
        return rest - self._origin if link == 1 else rest

    # ------------------------------------------------------------------ clouds
    def _cloud(self, n: int, seed: int):
        import trimesh

        key = (n, seed)
        if key in self._clouds:
            return self._clouds[key]
        meshes = [trimesh.util.concatenate((self._cloud_from_visuals and self.visuals[l]) or self.pieces[l])
                  for l in self.links]
        areas = np.array([m.area for m in meshes])
        counts = np.floor(areas / areas.sum() * n).astype(int)
        counts[np.argmax(areas)] += n - counts.sum()
        pts, nrm, link = [], [], []
        rest_offset = [np.zeros(3), np.asarray(self.joint.origin)]
        # Pieces of both links at rest (the child's shifted by the joint origin).
        all_planes = [convex_planes(m.copy().apply_translation(rest_offset[i]))
                      for i, l in enumerate(self.links) for m in self.pieces[l]]
        for i, (m, c) in enumerate(zip(meshes, counts)):
            # Oversample, then drop buried samples and keep exactly c.
            p, f = trimesh.sample.sample_surface(m, int(c) * 3 + 16, seed=seed + i)
            p, nn = np.asarray(p), np.asarray(m.face_normals)[f]
            rest = p + rest_offset[i]
            # Exposed: a small outward step enters no piece (the sample's own piece included:
            # stepping out of a face leaves it).
            keep = ~inside_convex(rest + 2e-4 * nn, all_planes)
            p, nn = p[keep], nn[keep]
            if len(p) < c:
                raise ObjectAssetError(f"{self.id}: could not sample {c} surface points on link {self.links[i]}")
            pts.append(p[:c]), nrm.append(nn[:c]), link.append(np.full(c, i))
        tt = lambda x: torch.as_tensor(np.concatenate(x), device=self.device)  # noqa: E731
        out = (tt(pts).to(self.dtype), tt(nrm).to(self.dtype), tt(link))
        self._clouds[key] = out
        return out

    def surface_points(self, q=0.0, n: int = 2048, seed: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (points B,n,3, outward normals B,n,3): a fixed, area-weighted sample per seed.

        Away from rest, parts slide into each other (a pen button into its barrel); samples
        buried more than 0.5 mm inside the object are then replaced by spare ones.
        """
        if n <= 0:
            raise ValueError(f"n must be positive, got {n}")
        seed = self.seed if seed is None else seed
        q = self.joint_states(q)
        if bool((q == 0).all()):
            local, nrm, link = self._cloud(n, seed)
            return self._place(local, link, q, nrm)
        local, nrm, link = self._cloud(n + n // 2, seed)
        pts, nrm = self._place(local, link, q, nrm)
        with torch.no_grad():
            exposed = self.signed_distance(pts, q) > -5e-4
        order = torch.argsort((~exposed).to(torch.int8), dim=1, stable=True)[:, :n]
        return torch.gather(pts, 1, order[..., None].expand(-1, -1, 3)), torch.gather(nrm, 1, order[..., None].expand(-1, -1, 3))

    def partial_points(self, q=0.0, view=(1.0, 0.0, 0.0), n: int = 2048, seed: int | None = None,
                       pixel: float = 2e-3) -> torch.Tensor:
        """A single-view cloud: the part of the surface a camera in direction ``view`` (from the
        object towards the camera) sees, by a z-buffer on a ``pixel`` grid -> B,n,3.

        Visible samples are drawn with replacement when fewer than n are visible.
        """
        v = torch.as_tensor(view, device=self.device, dtype=self.dtype)
        if v.shape != (3,) or not torch.isfinite(v).all() or v.norm() < 1e-9:
            raise ValueError(f"view must be a non-zero 3-vector, got {view}")
        v = v / v.norm()
        seed = self.seed if seed is None else seed
        pts, nrm = self.surface_points(q, 8 * n, seed)
        # Image-plane axes orthogonal to v.
        helper = torch.tensor([0.0, 0.0, 1.0], dtype=self.dtype, device=self.device)
        if abs(float(v @ helper)) > 0.9:
            helper = torch.tensor([1.0, 0.0, 0.0], dtype=self.dtype, device=self.device)
        a = torch.linalg.cross(v, helper)
        a = a / a.norm()
        b = torch.linalg.cross(v, a)
        out = []
        g = torch.Generator(device="cpu").manual_seed(seed)
        for k in range(pts.shape[0]):
            p = pts[k]
            depth = p @ v  # larger = nearer the camera
            u = torch.stack((p @ a, p @ b), -1)
            cell = torch.floor((u - u.min(0).values) / pixel).long()
            cid = cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1]
            best = torch.full((int(cid.max()) + 1,), -float("inf"), dtype=self.dtype, device=self.device)
            best = best.scatter_reduce(0, cid, depth, reduce="amax")
            visible = (depth >= best[cid] - pixel) & ((nrm[k] @ v) > 0)
            idx = torch.nonzero(visible).squeeze(1)
            pick = idx[torch.randint(len(idx), (n,), generator=g)] if len(idx) < n else \
                idx[torch.randperm(len(idx), generator=g)[:n]]
            out.append(p[pick])
        return torch.stack(out)

    # ------------------------------------------------------------------ distance
    def sdf_grids(self) -> dict[str, LinkSDF]:
        if self._sdf is None:
            self._sdf = {l: link_sdf(self.pieces[l]).to(self.device, self.dtype) for l in self.links}
        return self._sdf

    def signed_distance(self, points: torch.Tensor, q=0.0, cutoff: float | None = None) -> torch.Tensor:
        """points: B,P,3 (base frame) at joint states q (B or scalar) -> B,P signed distance (m).

        ``cutoff`` (m): points whose lower bound (``LinkSDF.lower_bound``: the distance to the
        base link's bounding box less a grid cell) exceeds it get that bound (constant: no
        gradient) instead of a grid lookup. Every point whose lookup reads at most the cutoff is
        looked up, so anything that only looks at distances up to the cutoff is exact, as
        penetration energies (relu(-d)) are with cutoff 0; most of a hand's collision samples
        are outside the box.
        """
        local = self._child_local(points, q)
        base, child = (self.sdf_grids()[l] for l in self.links)
        if cutoff is None:
            d = base(points)  # the base frame is the object frame
        else:
            with torch.no_grad():
                bound = base.lower_bound(points)
            look = (bound <= cutoff).flatten().nonzero().squeeze(1)
            d = bound.flatten().index_put((look,), base(points.reshape(-1, 3)[look])).view_as(bound)
        # The moving link only matters where its bounding box is nearer than the base surface:
        # a small cap or button is looked up for a small share of the points.
        with torch.no_grad():
            near = child.lower_bound(local) < d
        idx = near.flatten().nonzero().squeeze(1)
        if idx.numel() == 0:
            return d
        d_child = child(local.reshape(-1, 3)[idx])
        return d.flatten().index_put((idx,), torch.minimum(d.flatten()[idx], d_child)).view_as(d)

    def outward_normal(self, points: torch.Tensor, q=0.0) -> torch.Tensor:
        """points: B,P,3 (base frame) -> B,P,3 unit outward normals, the signed distance's
        gradient, detached (a direction, not a variable), also when the caller is in no_grad."""
        with torch.enable_grad():
            x = points.detach().requires_grad_(True)
            (g,) = torch.autograd.grad(self.signed_distance(x, q).sum(), x)
        return torch.nn.functional.normalize(g, dim=-1)

    def depth_inside(self, points: torch.Tensor, q=0.0, distances: torch.Tensor | None = None) -> torch.Tensor:
        """points: B,P,3 (base frame) at joint states q (B or scalar) -> B: summed depth (m) of
        the points inside the object, sum relu(-d) (``grasp.energies.hand_in_object``).

        The same value and gradient as that of ``signed_distance(points, q, cutoff=0.0)``, for
        less: the distances are looked up without autograd, and only the points found inside
        (a fraction of a percent of a hand's samples in synthesis) are looked up again through
        it, so the backward pass never visits the rest. ``distances`` (B,P): the points' signed
        distances already looked up (exact where negative, as any ``cutoff`` >= 0 gives them)."""
        B = points.shape[0]
        q = self.joint_states(q, B)
        with torch.no_grad():
            d0 = self.signed_distance(points, q, cutoff=0.0) if distances is None else distances
            b, p = torch.nonzero(d0 < 0, as_tuple=True)
        if b.numel() == 0:
            return points.sum((1, 2)) * 0.0  # zeros that keep the graph (a gradient of zero)
        d = self.signed_distance(points[b, p][:, None], q[b], cutoff=0.0)[:, 0]
        return points.new_zeros(B).index_add(0, b, torch.relu(-d))

    def label_points(self, name: str, q=0.0) -> tuple[torch.Tensor, torch.Tensor]:
        """Samples of a labelled surface at joint states q -> (B,M,3, B,M,3 normals)."""
        if name not in self.labels:
            raise KeyError(f"{self.id} has no labelled part {name!r}; parts: {sorted(self.labels)}")
        link, pts, nrm, _ = self.labels[name]
        local = self._to_link_frame(pts, link)
        return self._place(local, torch.full((len(pts),), link, device=self.device), q, nrm)

    def label_point(self, name: str, q=0.0) -> torch.Tensor:
        """A labelled point (e.g. the cap centre) at joint states q -> B,3."""
        if name not in self.label_positions:
            raise KeyError(f"{self.id} has no labelled point {name!r}; points: {sorted(self.label_positions)}")
        link, pos = self.label_positions[name]
        local = self._to_link_frame(pos[None], link)
        return self._place(local, torch.tensor([link], device=self.device), q)[:, 0]
