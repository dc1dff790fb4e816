"""Batched forward kinematics over a pytorch-kinematics chain, one tree level at a time.

pytorch-kinematics parses the URDF and supplies each frame's fixed offset and joint axis; its
own ``forward_kinematics`` walks the frames one by one with 4x4 products (about 9 ms for 1024
Shadow-hand poses on 2 cores). The same transforms are computed here with rotations and
translations kept apart (3x3 products are ~2x cheaper than 4x4 ones on the CPU), all joint
rotations in one Rodrigues evaluation, the wrist pose folded into the root, and one batched
product per tree level. Tests check it against pytorch-kinematics and MuJoCo.
"""

from __future__ import annotations

import torch

_FIXED, _REVOLUTE, _PRISMATIC = 0, 1, 2


def _rodrigues(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """axis: n,3 unit; angle: B,n -> B,n,3,3 rotation about each axis."""
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack((zero, -z, y, z, zero, -x, -y, x, zero), -1).reshape(-1, 3, 3)  # n,3,3
    s, c = torch.sin(angle)[..., None, None], torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device)
    return eye + s * K + (1 - c) * (K @ K)


class LevelFK:
    """(q B,n_joints in chain order, root R B,3,3, root t B,3) -> link (R B,L,3,3, t B,L,3)."""

    def __init__(self, chain, link_names: tuple[str, ...]):
        dev, dt = chain.device, chain.dtype
        frame_idx = [chain.frame_to_idx[n] for n in link_names]
        pos_of_frame = {f: i for i, f in enumerate(frame_idx)}
        L = len(link_names)
        parent, depth = [], []
        offsets = torch.empty(L, 4, 4, device=dev, dtype=dt)
        joint_slot = torch.zeros(L, dtype=torch.long)
        joint_type = torch.zeros(L, dtype=torch.long)
        for i, f in enumerate(frame_idx):
            path = chain.parents_indices[f].tolist()  # root ... f
            if len(path) > 1 and path[-2] not in pos_of_frame:
                raise ValueError(f"link {link_names[i]!r}: its parent frame is not among the requested links")
            parent.append(pos_of_frame[path[-2]] if len(path) > 1 else -1)
            depth.append(len(path) - 1)
            T = torch.eye(4, device=dev, dtype=dt)
            for off in (chain.link_offsets[f], chain.joint_offsets[f]):
                if off is not None:
                    T = T @ off[0]
            offsets[i] = T
            joint_type[i] = int(chain.joint_type_indices[f])
            joint_slot[i] = max(int(chain.joint_indices[f]), 0)
        if depth.count(0) != 1:
            raise ValueError("the chain must have exactly one root link")
        self.num_links = L
        self.root = depth.index(0)
        self.off_R, self.off_t = offsets[:, :3, :3].contiguous(), offsets[:, :3, 3].contiguous()
        axes = chain.axes[joint_slot.to(dev)]  # L,3 (meaningless for fixed links, masked below)
        self.link_axis = axes
        self.joint_slot = joint_slot.to(dev)
        self.revolute = (joint_type == _REVOLUTE).to(device=dev, dtype=dt)
        self.prismatic = (joint_type == _PRISMATIC).to(device=dev, dtype=dt)
        self.levels = []
        for d in range(1, max(depth) + 1):
            at = [i for i in range(L) if depth[i] == d]
            self.levels.append((torch.tensor(at, device=dev), torch.tensor([parent[i] for i in at], device=dev)))

    def __call__(self, q: torch.Tensor, root_R: torch.Tensor, root_t: torch.Tensor):
        B = q.shape[0]
        ql = q[:, self.joint_slot]  # B,L joint value of each link's parent joint
        J_R = _rodrigues(self.link_axis.to(q), ql * self.revolute.to(q))  # identity when not revolute
        J_t = (ql * self.prismatic.to(q))[..., None] * self.link_axis.to(q)  # zero when not prismatic
        off_R, off_t = self.off_R.to(q), self.off_t.to(q)
        # Local transform of each link in its parent: offset, then the joint.
        loc_R = off_R @ J_R
        loc_t = (off_R @ J_t[..., None])[..., 0] + off_t
        R = q.new_empty(B, self.num_links, 3, 3)
        t = q.new_empty(B, self.num_links, 3)
        R[:, self.root] = root_R @ loc_R[:, self.root]
        t[:, self.root] = (root_R @ loc_t[:, self.root, :, None])[..., 0] + root_t
        for at, par in self.levels:
            Rp, tp = R[:, par], t[:, par]
            R[:, at] = Rp @ loc_R[:, at]
            t[:, at] = (Rp @ loc_t[:, at, :, None])[..., 0] + tp
        return R, t
