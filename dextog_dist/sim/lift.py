"""The lift test (the paper's rule-stage check): can the grasp lift the object 5 cm?

Protocol, on SAPIEN's CPU backend without a render device:
* the object stands at rest on the ground (its base frame on z = 0, as synthesis assumes), free,
  with its joint held at rest by the springs of the task environments (``sim.envs.joint_drive``);
  the ground touches the object only when its task starts held (``tasks.Task.support``: pens);
* the floating hand (``sim.floating``) is set at the grasp pose, gravity off for the hand (an
  arm would carry it), self-collision off; finger drive targets are the grasp joints moved so
  that every fingertip pad goes ``squeeze_m`` further along its pad normal (damped least squares
  on the fingertip Jacobian from our FK), so the grip force is the PD stiffness times that;
* ``settle_s`` of closing with the wrist still, then the wrist's z target rises ``lift_m`` over
  ``lift_s`` and holds for ``hold_s``;
* pass when the object moved with the hand: the displacement of its bounding-box centre at
  rest (``slip_point="centre"``; its base origin with ``"origin"``) relative to the hand root,
  from the end of the closing to the end (``slip_from="closed"``; from the grasp, closing
  included, with ``"grasp"``), is at most ``max_slip_m``. How far the closing itself moved that
  point is ``close_slip_m`` of the result.

At the end of the settling the test also reads the contact forces on each object: the
ground's (``ground_n``), the hand's (``grip_n``, the sum of its contact normal forces) and the
horizontal part of the hand's (``grip_xy_n``: only horizontal normal forces give the friction
that carries the weight once the table is gone). ``failure_modes`` sorts the failures: ``loose``
(the hand touched the object with less than three times its weight in all: it never gripped),
``left`` (gripped, but the object rose less than half the lift: the hand went up without it) and
``slipped`` (rose with the hand, but ended more than ``max_slip_m`` off). The ground's force
sorts nothing: most lifting grasps also press their object into the table at the end of the
closing, and what separates them from the failures is ``grip_xy_n``
(docs/experiments/code-sim-physics.md#e-lift-forces).

Many grasps run in one scene at once, ``spacing_m`` apart (they never touch), one scene per
``batch`` grasps: SAPIEN's CPU cost is per body, so this amortises the loads and Python calls.
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from dextog_dist.config import LiftConfig
from dextog_dist.pose import GraspPose
from dextog_dist.sim.envs import MAX_DEPENETRATION_M_S
from dextog_dist.sim.floating import ROOT_JOINTS, floating_urdf, root_qpos

_SELF_COLLISION_BIT = 29  # group-2 bit shared by every hand link: PhysX then skips those pairs


@dataclass
class LiftResult:
    success: torch.Tensor  # B bool
    rise_m: torch.Tensor  # B: how far the object base rose
    slip_m: torch.Tensor  # B: the slip point's displacement in the hand root's frame (cfg.slip_from)
    # B each, N, at the end of the settling: the ground's and the hand's contact forces on the
    # object (sums of contact impulse magnitudes over the timestep; PhysX reports the normal
    # impulses), the object's weight, and the horizontal part of the hand's (summed per contact).
    ground_n: torch.Tensor | None = None
    grip_n: torch.Tensor | None = None
    weight_n: torch.Tensor | None = None
    grip_xy_n: torch.Tensor | None = None
    close_slip_m: torch.Tensor | None = None  # B: the same displacement over the closing alone


FAILURE_MODES = ("lifted", "loose", "left", "slipped")


def failure_modes(res: LiftResult, cfg: LiftConfig | None = None) -> list[str]:
    """Per grasp one of FAILURE_MODES (the module docstring says what each means); ``cfg`` the
    lift test's settings the result came from (its lift height)."""
    half = 0.5 * (cfg or LiftConfig()).lift_m
    out = []
    for ok, rise, grip, w in zip(res.success.tolist(), res.rise_m.tolist(), res.grip_n.tolist(),
                                 res.weight_n.tolist()):
        out.append("lifted" if ok else "loose" if grip < 3 * w else "left" if rise < half else "slipped")
    return out


def squeeze_targets(hand, pose: GraspPose, distance, iters: int = 3, damping: float = 1e-4,
                    offset: torch.Tensor | None = None) -> torch.Tensor:
    """B,J joint targets that move each fingertip pad ``distance`` along its outward pad normal
    (into the object), and then by ``offset`` (B,F,3, m) when given, by damped least squares on
    the fingertip positions; clamped to limits. ``distance``: one value, per fingertip (F,) or
    per grasp and fingertip (B,F)."""
    lp = hand.link_poses(pose)
    tips, normals = hand.fingertips(lp)
    dist = torch.as_tensor(distance, dtype=tips.dtype)
    goal = tips + (dist[..., None] if dist.dim() else dist) * normals
    goal = (goal if offset is None else goal + offset.to(goal)).detach()
    q = pose.qpos.detach().clone()
    for _ in range(iters):
        def tip_fn(qq):
            p = GraspPose(trans=pose.trans.detach(), rot6d=pose.rot6d.detach(), qpos=qq, batch_size=pose.batch_size)
            return hand.fingertips(hand.link_poses(p))[0].sum(0)  # F,3: grasps are independent

        J = torch.autograd.functional.jacobian(tip_fn, q)  # F,3,B,J
        J = J.permute(2, 0, 1, 3).reshape(q.shape[0], -1, q.shape[1])  # B,3F,J
        p = GraspPose(trans=pose.trans.detach(), rot6d=pose.rot6d.detach(), qpos=q, batch_size=pose.batch_size)
        err = (goal - hand.fingertips(hand.link_poses(p))[0]).reshape(q.shape[0], -1, 1)
        JJt = J @ J.transpose(1, 2) + damping * torch.eye(J.shape[1])
        q = q + (J.transpose(1, 2) @ torch.linalg.solve(JJt, err)).squeeze(-1)
        q = torch.maximum(torch.minimum(q, hand.joint_upper), hand.joint_lower)
    return q


def _object_joint_drives(art, stiffness: float | None) -> None:
    from dextog_dist.sim.envs import joint_drive

    for j in art.get_active_joints():  # the same springs as the task environments
        j.set_drive_properties(*joint_drive(j.type, stiffness))
        j.set_drive_target(0.0)


def lift_test(hand, obj_folder, pose: GraspPose, cfg: LiftConfig | None = None, progress: bool = False) -> LiftResult:
    """Run the lift test for B grasps of one object (poses in the object's base frame at rest)."""
    cfg = cfg or LiftConfig()
    parts = []
    B = pose.batch_size[0]
    if B == 0:  # no scene to build (and the squeeze's Jacobian has no rows to shape)
        empty = torch.zeros(0)
        return LiftResult(torch.zeros(0, dtype=torch.bool), *[empty] * 7)
    targets = squeeze_targets(hand, pose, cfg.squeeze_m) if cfg.squeeze_m > 0 else pose.qpos.detach()
    point = slip_point(obj_folder, cfg)
    from tqdm import tqdm

    with physx_defaults(cfg):
        for s in tqdm(range(0, B, cfg.batch), desc="lift test", unit="scene", disable=not progress, leave=False):
            e = min(B, s + cfg.batch)
            parts.append(_lift_scene(hand, obj_folder, pose[s:e], targets[s:e], cfg, point))
    return LiftResult(*(torch.cat([getattr(r, f.name) for r in parts]) for f in dataclasses.fields(LiftResult)))


def slip_point(obj_folder, cfg: LiftConfig) -> np.ndarray:
    """The object point (its base frame) whose movement in the hand is the slip."""
    if cfg.slip_point == "origin":
        return np.zeros(3)
    from dextog_dist.grasp.metrics import object_frame_info
    from dextog_dist.objects.model import ObjectModel

    return object_frame_info(ObjectModel.load(obj_folder))[0]


@contextlib.contextmanager
def physx_defaults(cfg: LiftConfig):
    """PhysX's process-wide defaults for new shapes, bodies and materials set to the lift
    test's own (``cfg``; SAPIEN's defaults otherwise) while it builds and runs its scenes, then
    put back: ManiSkill sets them for its envs, so without this the test's physics depended on
    what the process ran before."""
    from sapien import physx

    shape, body, mat = physx.get_shape_config(), physx.get_body_config(), physx.get_default_material()  # copies
    physx.set_shape_config(contact_offset=cfg.contact_offset_m)
    physx.set_body_config(solver_position_iterations=cfg.solver_position_iterations)
    physx.set_default_material(0.3, 0.3, 0.1)  # the ground's (SAPIEN's default); hand and object set theirs
    try:
        yield
    finally:
        physx.set_shape_config(shape)
        physx.set_body_config(body)
        physx.set_default_material(mat.static_friction, mat.dynamic_friction, mat.restitution)


def _lift_scene(hand, obj_folder, pose: GraspPose, targets: torch.Tensor, cfg: LiftConfig,
                point: np.ndarray) -> LiftResult:
    import sapien

    from pathlib import Path

    B = pose.batch_size[0]
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    scene.set_timestep(cfg.timestep)
    ground = scene.add_ground(0.0, render=False)
    from dextog_dist.sim.envs import SUPPORT_IGNORE_BIT, hand_hits_support

    # A held object's support (tasks.Task.support) is the object's alone: the hand passes through.
    ignore = 0 if hand_hits_support(obj_folder) else 1 << SUPPORT_IGNORE_BIT
    if ignore:
        for shape in ground.find_component_by_type(sapien.physx.PhysxRigidStaticComponent).get_collision_shapes():
            g = shape.get_collision_groups()
            g[2] |= ignore
            shape.set_collision_groups(g)
    hand_urdf = str(floating_urdf(hand))
    obj_urdf = str(Path(obj_folder) / "object_novisual.urdf")
    from dextog_dist.sim.envs import stated_stiffness

    stiffness = stated_stiffness(obj_folder)
    side = int(np.ceil(np.sqrt(B)))
    offsets = np.array([[(i % side) * cfg.spacing_m, (i // side) * cfg.spacing_m, 0.0] for i in range(B)])
    R = pose.rotation().detach().double().numpy()
    root6 = root_qpos(R, pose.trans.detach().double().numpy())
    qf, qt = pose.qpos.detach().double().numpy(), targets.detach().double().numpy()
    hands, objects, z_joints = [], [], []
    for i in range(B):
        ol = scene.create_urdf_loader()
        ol.fix_root_link = False
        ol.set_material(cfg.friction, cfg.friction, 0.0)
        o = ol.load(obj_urdf)
        o.set_root_pose(sapien.Pose(offsets[i]))
        _object_joint_drives(o, stiffness)
        for link in o.get_links():
            # A slightly penetrating grasp must not shoot the object off (every link here; the
            # env bounds the base alone, at the same speed).
            link.set_max_depenetration_velocity(MAX_DEPENETRATION_M_S)
        hl = scene.create_urdf_loader()
        hl.fix_root_link = True
        hl.set_material(cfg.friction, cfg.friction, 0.0)
        h = hl.load(hand_urdf)
        h.set_root_pose(sapien.Pose(offsets[i]))
        for link in h.get_links():
            link.set_disable_gravity(True)
            for shape in link.get_collision_shapes():
                g = shape.get_collision_groups()
                g[2] |= (1 << _SELF_COLLISION_BIT) | ignore
                shape.set_collision_groups(g)
        names = [j.name for j in h.get_active_joints()]
        value = dict(zip(ROOT_JOINTS, root6[i]))
        target = dict(value)
        for k, jn in enumerate(hand.joint_names):
            value[jn], target[jn] = qf[i, k], qt[i, k]
        h.set_qpos(np.array([value[n] for n in names]))
        for j in h.get_active_joints():
            if j.name in ROOT_JOINTS:
                j.set_drive_properties(1e5 if j.type == "prismatic" else 1e4, 1e3 if j.type == "prismatic" else 1e2,
                                       force_limit=1e4)
            else:
                j.set_drive_properties(cfg.finger_stiffness, cfg.finger_damping, force_limit=cfg.finger_force_limit)
            j.set_drive_target(target[j.name])
        z_joints.append(h.get_active_joints()[names.index("root_z")])
        hands.append(h), objects.append(o)
    hand_root = [h.find_link_by_name(hand.spec.root_link) for h in hands]

    at_point = sapien.Pose(np.asarray(point, dtype=np.float64))

    def in_hand():  # B,3: the slip point in each hand root's frame
        return np.array([(lk.get_pose().inv() * o.get_root_pose() * at_point).p for o, lk in zip(objects, hand_root)])

    def rises():
        return np.array([o.get_root_pose().p[2] for o in objects])

    p0, z_obj0 = in_hand(), rises()
    z0 = root6[:, 2]
    n_settle = int(round(cfg.settle_s / cfg.timestep))
    n_lift = max(1, int(round(cfg.lift_s / cfg.timestep)))
    n_hold = int(round(cfg.hold_s / cfg.timestep))
    for _ in range(n_settle):
        scene.step()
    ground_n, grip_n, grip_xy_n = _object_forces(scene, objects, hands, ground, cfg.timestep)
    pc = in_hand()
    for k in range(n_lift + n_hold):
        frac = min(1.0, (k + 1) / n_lift)
        for i, j in enumerate(z_joints):
            j.set_drive_target(z0[i] + frac * cfg.lift_m)
        scene.step()
    p1 = in_hand()
    close_slip = np.linalg.norm(pc - p0, axis=1)
    slip = np.linalg.norm(p1 - (pc if cfg.slip_from == "closed" else p0), axis=1)
    rise = rises() - z_obj0
    ok = (slip <= cfg.max_slip_m) & np.isfinite(slip)
    weight = [9.81 * sum(link.get_mass() for link in o.get_links()) for o in objects]
    f32 = dict(dtype=torch.float32)
    return LiftResult(torch.as_tensor(ok), torch.as_tensor(rise, **f32), torch.as_tensor(slip, **f32),
                      torch.as_tensor(ground_n, **f32), torch.as_tensor(grip_n, **f32), torch.as_tensor(weight, **f32),
                      torch.as_tensor(grip_xy_n, **f32), torch.as_tensor(close_slip, **f32))


def _object_forces(scene, objects, hands, ground, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per grasp: the ground's and the hand's contact forces on the object now (N), and the
    horizontal part of the hand's."""
    owner = {}  # entity id -> (grasp, "object" | "hand")
    for i, (o, h) in enumerate(zip(objects, hands)):
        owner.update({link.entity.per_scene_id: (i, "object") for link in o.get_links()})
        owner.update({link.entity.per_scene_id: (i, "hand") for link in h.get_links()})
    ground_id = ground.per_scene_id
    g, h, hxy = np.zeros(len(objects)), np.zeros(len(objects)), np.zeros(len(objects))
    for c in scene.get_contacts():
        a, b = (body.entity.per_scene_id for body in c.bodies)
        for x, y in ((a, b), (b, a)):
            if owner.get(x, (None, ""))[1] != "object":
                continue
            force = sum(np.linalg.norm(p.impulse) for p in c.points) / dt
            if y == ground_id:
                g[owner[x][0]] += force
            elif owner.get(y, (None, ""))[1] == "hand":
                h[owner[x][0]] += force
                hxy[owner[x][0]] += np.linalg.norm(sum(np.asarray(p.impulse)[:2] for p in c.points)) / dt
    return g, h, hxy
