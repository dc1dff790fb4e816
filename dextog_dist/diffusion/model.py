"""DexDiffu: a DDPM over normalised grasp poses conditioned on the object cloud, the hand's own
cloud at the current noisy pose (forward kinematics) and a sentence embedding.

Pose vector (the network's x): [trans / trans_scale | rot6d x rot_scale | joints mapped to
[-1, 1]] (``pose.PoseNormalizer`` + ``pack``). Clouds are divided by ``trans_scale`` too,
so both encoders see coordinates of about unit size.

The network's frame (``DiffusionConfig.trans_origin``): "centre" (default) shifts the object's
base frame to the bounding-box centre of the object cloud it is given, in training and sampling
alike, so translations are a grasp's offset from the object (about +-0.15 m) rather than from a
base origin that sits under the object, and a 0.1 m trans_scale keeps them within about +-2
units. Why: a noise level sigma is sigma x trans_scale of wrist and about sigma / rot_scale rad
of rotation, and with the old 0.25 m and 1 the cosine schedule's finest level (sigma 0.025)
was already 6 mm of wrist and 5 mm at the fingertips: samples ended ~1 cm off the surface
(config.DiffusionConfig has the measurements). "base" with rot_scale 1 is the space of
checkpoints written before these fields existed.

Loss (paper eq. 6): L = L_D + lambda_R L_R with L_D the noise MSE and L_R the mean squared
distance (in units of trans_scale) between the hand cloud at the clean pose and at the pose
x0_hat recovered from the predicted noise. Choice made here: L_R is weighted per sample by
alpha_bar_t, because x0_hat carries the noise error amplified by 1/sqrt(alpha_bar_t) (300x at
the last cosine step), and unweighted the noisiest steps drown the term.

Classifier-free guidance: during training the text embedding is replaced by a learned null
embedding with probability ``uncond_prob``; sampling without text uses the null embedding (the
task-agnostic model), and with text and guidance w it uses eps_null + w (eps_text - eps_null).
"""

from __future__ import annotations

import torch
from torch import nn

from dextog_dist.config import DiffusionConfig
from dextog_dist.diffusion import schedule as S
from dextog_dist.diffusion.networks import Denoiser, PointNet, TextMLP, with_flag
from dextog_dist.pose import GraspPose, matrix_to_rot6d, pack, pose_dim, rot6d_to_matrix, unpack


class ConditionError(ValueError):
    """A point cloud or text condition is empty, non-finite or of the wrong shape."""


def check_cloud(points: torch.Tensor, what: str = "object point cloud") -> torch.Tensor:
    if points.dim() not in (2, 3) or points.shape[-1] != 3:
        raise ConditionError(f"{what}: expected (N,3) or (B,N,3), got shape {tuple(points.shape)}")
    if points.shape[-2] == 0:
        raise ConditionError(f"{what} is empty")
    if not torch.isfinite(points).all():
        raise ConditionError(f"{what} contains NaN or infinite values")
    return points


def sample_bf16(precision: str, device: torch.device) -> bool:
    """Whether sampling runs the networks in bfloat16 (DiffusionConfig.sample_precision)."""
    if precision == "auto":
        amx = getattr(torch.cpu, "_is_amx_tile_supported", None)  # private: absent in some builds
        return device.type == "cpu" and amx is not None and bool(amx())
    return precision == "bf16" and device.type == "cpu"


class GraspGenerator(nn.Module):
    """What DexDiffu and the CVAE baseline share: the pose normaliser, the object encoder, the
    text MLP with its learned null embedding, and FK of network-space poses to hand clouds."""

    def __init__(self, hand, cfg: DiffusionConfig, text_dim: int):
        super().__init__()
        self.hand, self.cfg, self.text_dim = hand, cfg, text_dim
        self.normalizer = hand.normalizer(cfg.trans_scale, cfg.rot_scale)
        self.D = pose_dim(hand.num_joints)
        self.object_encoder = PointNet(4, cfg.point_feature, activation=cfg.point_activation)
        self.text_mlp = TextMLP(text_dim, cfg.text_feature)
        self.null_text = nn.Parameter(torch.zeros(text_dim))
        # A fixed, spread subset of the hand's surface cloud (N2 points) for encoders and L_R.
        g = torch.Generator().manual_seed(0)
        n_all = hand.surface_local.shape[0]
        idx = torch.randperm(n_all, generator=g)[: min(cfg.hand_points, n_all)].sort().values
        self.register_buffer("hand_idx", idx, persistent=False)

    # --------------------------------------------------------------------------- geometry
    def poses(self, x: torch.Tensor) -> GraspPose:
        """Network-space B,D -> metric GraspPose (rot6d as produced, not re-orthonormalised)."""
        return self.normalizer.denormalize(unpack(x))

    def encode_pose(self, pose: GraspPose, origin: torch.Tensor | None = None) -> torch.Tensor:
        """Metric poses -> network space; ``origin`` (B,3 or 3): the network frame's origin in
        the object frame (``frame_origin``), none = the object frame itself."""
        if origin is not None:
            pose = GraspPose(trans=pose.trans - origin, rot6d=pose.rot6d, qpos=pose.qpos, batch_size=pose.batch_size)
        return pack(self.normalizer.normalize(pose))

    def frame_origin(self, object_points: torch.Tensor) -> torch.Tensor:
        """(...,N,3) object clouds -> (...,3) origin of the network's frame (trans_origin)."""
        if self.cfg.trans_origin == "base":
            return object_points.new_zeros(object_points.shape[:-2] + (3,))
        return (object_points.amax(-2) + object_points.amin(-2)) / 2

    def training_inputs(self, pose: GraspPose, object_points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(metric poses B, clouds B,N1,3 in the object frame) -> (x0 B,D, clouds in the network
        frame): what ``loss`` takes."""
        origin = self.frame_origin(object_points)
        return self.encode_pose(pose, origin), object_points - origin[..., None, :]

    def x0_bounds(self, clip_x0: float) -> torch.Tensor:
        """D: the per-coordinate bound on a sampling step's clean-pose estimate in network units:
        ``clip_x0`` for the joints (in [-1, 1]), ``clip_x0`` x rot_scale for rot6d,
        trans_clip / trans_scale for the translation (with a 0.1 m scale translations reach
        about +-2 units)."""
        b = torch.full((self.D,), float(clip_x0))
        b[:3] = self.cfg.trans_clip / self.cfg.trans_scale
        b[3:9] *= self.cfg.rot_scale
        return b

    def finish(self, x: torch.Tensor, origin: torch.Tensor | None = None) -> GraspPose:
        """Network-space samples -> metric poses in the object frame, with orthonormal rotations
        and joints in limits; ``origin`` as in ``encode_pose``."""
        pose = self.poses(x)
        trans = pose.trans if origin is None else pose.trans + origin
        return GraspPose(trans=trans, rot6d=matrix_to_rot6d(rot6d_to_matrix(pose.rot6d)),
                         qpos=torch.maximum(torch.minimum(pose.qpos, self.hand.joint_upper), self.hand.joint_lower),
                         batch_size=x.shape[:1])

    def hand_cloud(self, x: torch.Tensor, idx: torch.Tensor | None = None) -> torch.Tensor:
        """B,D network-space poses -> B,N2,3 hand surface points (metres, object frame)."""
        idx = self.hand_idx if idx is None else idx
        lp = self.hand.link_poses(self.poses(x))
        return self.hand.points_on_links(self.hand.surface_local[idx], self.hand.surface_link[idx], lp)

    # --------------------------------------------------------------------------- conditions
    def object_feature(self, object_points: torch.Tensor) -> torch.Tensor:
        return self.object_encoder(with_flag(object_points / self.cfg.trans_scale, 0.0))

    def text_feature(self, text_emb: torch.Tensor | None, batch: int, drop: torch.Tensor | None = None) -> torch.Tensor:
        if text_emb is None:
            e = self.null_text.expand(batch, -1)
        else:
            if text_emb.shape[-1] != self.text_dim:
                raise ConditionError(f"text embedding has {text_emb.shape[-1]} dims, the model expects {self.text_dim}")
            if not torch.isfinite(text_emb).all():
                raise ConditionError("text embedding contains NaN or infinite values")
            e = text_emb.expand(batch, -1) if text_emb.dim() == 1 else text_emb
            if drop is not None:
                e = torch.where(drop[:, None], self.null_text.expand_as(e), e)
        return self.text_mlp(e)

    def _conditions(self, object_points: torch.Tensor, n: int, text_emb: torch.Tensor | None):
        """-> (device, object feature n,F, text feature n,T, frame origin 3 on the device)."""
        check_cloud(object_points)
        if object_points.dim() == 2:
            object_points = object_points[None]
        dev = next(self.parameters()).device
        object_points = object_points.to(dev)
        origin = self.frame_origin(object_points)
        obj_feat = self.object_feature(object_points - origin[..., None, :]).expand(n, -1)
        return dev, obj_feat, self.text_feature(None if text_emb is None else text_emb.to(dev), n), origin[0]

    def recon_loss(self, x0_hat: torch.Tensor, x0: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
        """Mean squared hand-cloud distance (units of trans_scale) between two pose batches."""
        d = (self.hand_cloud(x0_hat) - self.hand_cloud(x0)) / self.cfg.trans_scale
        per = (d ** 2).sum(-1).mean(-1)
        return (per if weight is None else weight * per).mean()


class DexDiffu(GraspGenerator):
    def __init__(self, hand, cfg: DiffusionConfig, text_dim: int):
        super().__init__(hand, cfg, text_dim)
        pf = cfg.point_feature
        self.hand_encoder = PointNet(4, pf, activation=cfg.point_activation) if cfg.hand_encoder else None
        cond = pf + (pf if cfg.hand_encoder else 0) + cfg.text_feature
        self.denoiser = Denoiser(self.D, cond, cfg.hidden, cfg.units, cfg.time_feature)
        self.schedule = S.make_schedule(cfg.steps, cfg.schedule, cfg.beta_start, cfg.beta_end)

    def eps(self, xt: torch.Tensor, t: torch.Tensor, obj_feat: torch.Tensor, text_feat: torch.Tensor,
            bf16: bool | None = None) -> torch.Tensor:
        """Predicted noise; ``bf16`` (default: the training flag cfg.bf16) autocasts the hand
        encoder and the denoiser to bfloat16 on CPU."""
        bf16 = self.cfg.bf16 if bf16 is None else bf16
        cloud = None
        if self.hand_encoder is not None:
            # The cloud of the *input* pose: a condition, not a path for gradients. FK stays in
            # float32 (outside the autocast): millimetres matter there.
            with torch.no_grad():
                cloud = self.hand_cloud(xt)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16 and xt.device.type == "cpu"):
            feats = [obj_feat]
            if cloud is not None:
                feats.append(self.hand_encoder(with_flag(cloud / self.cfg.trans_scale, 1.0)))
            feats.append(text_feat)
            out = self.denoiser(xt, t, torch.cat(feats, -1))
        return out.float()

    # --------------------------------------------------------------------------- training
    def loss(self, x0: torch.Tensor, object_points: torch.Tensor, text_emb: torch.Tensor | None,
             generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """x0: B,D clean network-space poses; object_points: B,N1,3 in the network frame (both
        from ``training_inputs``); text_emb: B,E."""
        B, dev = x0.shape[0], x0.device
        t = torch.randint(self.cfg.steps, (B,), generator=generator).to(dev)
        noise = torch.randn(x0.shape, generator=generator).to(dev)
        xt = S.q_sample(self.schedule, x0, t, noise)
        drop = (torch.rand(B, generator=generator) < self.cfg.uncond_prob).to(dev)
        eps = self.eps(xt, t, self.object_feature(object_points), self.text_feature(text_emb, B, drop))
        l_d = ((eps - noise) ** 2).mean()
        out = {"loss_d": l_d}
        if self.cfg.lambda_r > 0:
            x0_hat = S.predict_x0(self.schedule, xt, t, eps)
            l_r = self.recon_loss(x0_hat, x0, weight=self.schedule.alpha_bar.to(dev)[t])
            out["loss_r"] = l_r
            out["loss"] = l_d + self.cfg.lambda_r * l_r
        else:
            out["loss"] = l_d
        return out

    # --------------------------------------------------------------------------- sampling
    @torch.no_grad()
    def sample(self, object_points: torch.Tensor, n: int, text_emb: torch.Tensor | None = None,
               sampler: str | None = None, steps: int | None = None, guidance: float | None = None,
               generator: torch.Generator | None = None, clip_x0: float = 1.2, eta: float | None = None) -> GraspPose:
        """n grasps for one object cloud (N1,3, object frame), one text embedding (E,) or none
        (task-agnostic). Returns metric poses in the object frame with orthonormal rotations.
        ``clip_x0`` bounds each step's estimate of the clean pose (``x0_bounds``): an early
        estimate carries the noise error times 1/sqrt(alpha_bar). ``sampler``, ``steps``,
        ``guidance`` and ``eta`` (DDIM's noise) default to the model's config."""
        cfg = self.cfg
        sampler = sampler or cfg.sampler
        eta = cfg.ddim_eta if eta is None else eta
        guidance = cfg.guidance if guidance is None else guidance
        dev, obj_feat, cond, origin = self._conditions(object_points, n, text_emb)
        bound = self.x0_bounds(clip_x0).to(dev)
        bf16 = sample_bf16(cfg.sample_precision, dev)
        guided = text_emb is not None and guidance != 1.0
        null = self.text_feature(None, n) if guided else None
        x = torch.randn(n, self.D, generator=generator).to(dev)

        def eps_at(x, t):
            tt = torch.full((n,), t, dtype=torch.long, device=dev)
            if not guided:
                return self.eps(x, tt, obj_feat, cond, bf16)
            e = self.eps(torch.cat((x, x)), torch.cat((tt, tt)), torch.cat((obj_feat, obj_feat)), torch.cat((cond, null)), bf16)
            e_c, e_u = e.chunk(2)
            return e_u + guidance * (e_c - e_u)

        sched = self.schedule
        if sampler == "ddpm":
            for t in range(cfg.steps - 1, -1, -1):
                x = S.ddpm_step(sched, x, t, eps_at(x, t), generator, bound)
        elif sampler == "ddim":
            ts = S.timesteps(cfg.steps, steps or cfg.sample_steps)
            for i, t in enumerate(ts):
                t_prev = ts[i + 1] if i + 1 < len(ts) else -1
                x = S.ddim_step(sched, x, t, t_prev, eps_at(x, t), bound, eta, generator)
        else:
            raise ValueError(f"unknown sampler {sampler!r}: use 'ddpm' or 'ddim'")
        return self.finish(x, origin)
