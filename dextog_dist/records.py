"""The grasp record every stage passes, and its key names (defined once, here).

A ``GraspRecord`` batch of N grasps carries, per grasp: the pose (the hand root link in the
object's base frame), which object, task and text it belongs to, the object's joint state
(``object_qpos``, raw joint values: radians or metres), metrics, the verification result and
its provenance (the stage that produced it and the model version). Metrics and verification are open TensorDicts: stages add the fields
they measure under the names below; a value not measured yet is NaN.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, tensorclass

from dextog_dist.grasp.pose import GraspPose


class Keys:
    """Nested key names of a record viewed as a TensorDict (``record.to_tensordict()``)."""

    POSE = "pose"
    TRANS = ("pose", "trans")
    ROT6D = ("pose", "rot6d")
    QPOS = ("pose", "qpos")
    HAND = "hand"
    OBJECT_ID = "object_id"
    TASK_ID = "task_id"
    TEXT = "text"
    OBJECT_QPOS = "object_qpos"
    SOURCE = "source"
    MODEL_VERSION = "model_version"
    METRICS = "metrics"
    Q1 = ("metrics", "q1")
    PENETRATION_CM = ("metrics", "penetration_cm")
    SELF_PENETRATION = ("metrics", "self_penetration")
    LIFT_OK = ("metrics", "lift_ok")
    VERIFICATION = "verification"
    SUCCESS = ("verification", "success")  # share of verification trials that succeeded
    TRIALS = ("verification", "trials")


class Provenance:
    """Which stage produced a grasp (the paper's data-engine stages)."""

    ANALYTIC = "analytic"  # task-agnostic planner
    RULE = "rule"  # passed a task's rule filter
    AMPLIFIED = "amplified"  # bootstrapped (or generated) by DexDiffu
    VERIFIED = "verified"  # succeeded under the simulation verifier
    ALL = (ANALYTIC, RULE, AMPLIFIED, VERIFIED)  # the dataset format's sources


TASK_AGNOSTIC = "lift_and_hold"


@tensorclass
class GraspRecord:
    pose: GraspPose
    object_qpos: torch.Tensor  # N,K object joint values (K = 1 for every DexTOG object)
    model_version: torch.Tensor  # N int64, -1 when no model produced the grasp
    metrics: TensorDict  # N: q1, penetration_cm, ... (NaN = not measured)
    verification: TensorDict  # N: success, trials, reward terms
    hand: str
    object_id: str
    task_id: str
    text: str
    source: str

    @classmethod
    def create(cls, pose: GraspPose, *, hand: str, object_id: str | Sequence[str], task_id: str | Sequence[str],
               text: str | Sequence[str], source: str | Sequence[str], object_qpos: float | torch.Tensor = 0.0,
               model_version: int | torch.Tensor = -1) -> GraspRecord:
        """Records for N poses; scalar fields are broadcast to every grasp."""
        if pose.batch_dims != 1:
            raise ValueError(f"a record batch needs a 1-D pose batch, got batch size {tuple(pose.batch_size)}")
        n = pose.batch_size[0]

        def per_grasp(v, what):
            if isinstance(v, str):
                return [v] * n
            v = list(v)
            if len(v) != n:
                raise ValueError(f"{what}: {len(v)} values for {n} grasps")
            return v

        sources = per_grasp(source, "source")
        bad = sorted(set(sources) - set(Provenance.ALL))
        if bad:
            raise ValueError(f"unknown provenance {bad}; known: {Provenance.ALL}")
        dev = pose.trans.device
        oq = torch.as_tensor(object_qpos, dtype=pose.trans.dtype, device=dev)
        oq = oq.reshape(n, -1).clone() if oq.dim() and oq.shape[0] == n else oq.reshape(1, -1).expand(n, -1).clone()
        version = torch.as_tensor(model_version, dtype=torch.int64, device=dev).expand(n).clone()
        return cls(pose=pose, object_qpos=oq, model_version=version,
                   metrics=TensorDict({}, batch_size=[n], device=dev),
                   verification=TensorDict({}, batch_size=[n], device=dev),
                   hand=[hand] * n, object_id=per_grasp(object_id, "object_id"),
                   task_id=per_grasp(task_id, "task_id"), text=per_grasp(text, "text"),
                   source=sources, batch_size=[n])

    def with_metric(self, name: str, value: torch.Tensor) -> GraspRecord:
        """A copy with ``metrics[name]`` set (N values)."""
        out = self.clone(recurse=False)
        out.metrics = self.metrics.clone(recurse=False).set(name, value)
        return out
