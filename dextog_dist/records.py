"""The grasp record and its column schema, defined once here.

Two views of the same grasps:

* ``GraspRecord`` (a tensorclass, N grasps): what stages compute with. Per grasp: the pose (the
  hand root link in the object's base frame), object, task and text, the object's joint state
  (``object_qpos``, radians or metres), metrics (``q1``, ``pen_cm``; NaN = not measured), the
  verification (``success``: int8 -1 unverified / 0 / 1, ``share``: the share of episodes that
  succeeded) and the provenance (stage and model version).
* Columns (a dict of numpy arrays, ``Columns`` names them): what crosses a process or the disk
  (the dataset-v1 npz files, the loop's store, Ray messages). ``to_columns`` / ``from_columns``
  are the only conversions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, tensorclass

from dextog_dist.pose import GraspPose, matrix_to_rot6d

TASK_AGNOSTIC = "lift_and_hold"


class Provenance:
    """Which stage produced a grasp (the paper's data-engine stages)."""

    ANALYTIC = "analytic"  # task-agnostic planner
    RULE = "rule"  # passed a task's rule filter
    AMPLIFIED = "amplified"  # bootstrapped (or generated) by DexDiffu
    VERIFIED = "verified"  # succeeded under the simulation verifier
    ALL = (ANALYTIC, RULE, AMPLIFIED, VERIFIED)  # the dataset format's sources


class Columns:
    """Column names and dtypes (dataset format v1; the store adds ``UID``)."""

    TRANS = "trans"  # float32 N,3 metres
    ROT = "rot"  # float32 N,3,3 rotation matrix of the root link
    QPOS = "qpos"  # float32 N,J radians, the hand's joint order
    OBJECT_QPOS = "object_qpos"  # float32 N,K
    TASK = "task"  # str N
    TEXT = "text"  # str N
    KIND = "kind"  # str N: task_agnostic | task_oriented
    SOURCE = "source"  # str N: Provenance.ALL
    Q1 = "q1"  # float32 N, NaN = not measured
    PEN_CM = "pen_cm"  # float32 N, NaN = not measured
    SUCCESS = "success"  # int8 N: -1 unverified, 0 failed, 1 succeeded
    # How the verdict was reached (datasets before 2026-12-22 lack these; readers fill the
    # defaults): the success share over the k starts, the first of the k consecutive start
    # seeds (each places the object and jitters the hand), and the verifier: the task's PPO
    # policy version (frames it was trained on), SCRIPTED for the scripted controller.
    SHARE = "share"  # float32 N, NaN = not verified
    START_SEED = "start_seed"  # int64 N, -1 = not verified
    POLICY = "policy"  # int64 N, NOT_VERIFIED / SCRIPTED / a PPO policy version >= 0
    UID = "uid"  # str N, the store's key (not in datasets)

    FLOAT = {TRANS: 2, ROT: 3, QPOS: 2, OBJECT_QPOS: 2, Q1: 1, PEN_CM: 1}  # name -> dims
    STR = (TASK, TEXT, KIND, SOURCE)
    VERDICT = {SHARE: np.float32(np.nan), START_SEED: np.int64(-1), POLICY: np.int64(-2)}  # name -> default
    ALL = (*FLOAT, *STR, SUCCESS, *VERDICT)
    KINDS = ("task_agnostic", "task_oriented")
    UNVERIFIED = -1
    SCRIPTED = -1  # POLICY: the scripted controller
    NOT_VERIFIED = -2  # POLICY: no verdict yet


def with_verdict_defaults(cols: dict) -> dict:
    """Columns written before the verdict columns existed, with their defaults (unverified)."""
    if not cols or all(k in cols for k in Columns.VERDICT):
        return cols
    n = n_rows(cols)
    return {**{k: np.full(n, v, dtype=np.asarray(v).dtype) for k, v in Columns.VERDICT.items()}, **cols}


def kind_of(task: str) -> str:
    return Columns.KINDS[0] if task == TASK_AGNOSTIC else Columns.KINDS[1]


def n_rows(cols: dict) -> int:
    return len(cols[Columns.TRANS]) if cols else 0


def take(cols: dict, index) -> dict:
    """The rows ``index`` (a mask or indices) of every column."""
    return {k: v[index] for k, v in cols.items()}


def concat(parts: Sequence[dict]) -> dict:
    """Rows of several column dicts with the same fields, in order; {} when all are empty."""
    parts = [p for p in parts if n_rows(p)]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else {}


def relabel(cols: dict, *, task: str | None = None, texts: Sequence[str] | None = None, source: str | None = None,
            success: int | np.ndarray | None = None, share=None, start_seed=None, policy=None) -> dict:
    """A copy with the named fields replaced (scalars broadcast over the rows; kind follows task)."""
    out = dict(cols)
    n = n_rows(cols)
    if task is not None:
        out[Columns.TASK] = np.array([task] * n, dtype=str)
        out[Columns.KIND] = np.array([kind_of(task)] * n, dtype=str)
    if texts is not None:
        if len(texts) != n:
            raise ValueError(f"relabel: {len(texts)} texts for {n} grasps")
        out[Columns.TEXT] = np.array(list(texts), dtype=str)
    if source is not None:
        out[Columns.SOURCE] = np.array([source] * n, dtype="<U16")
    if success is not None:
        out[Columns.SUCCESS] = np.broadcast_to(np.asarray(success, dtype=np.int8), (n,)).copy()
    for key, val in ((Columns.SHARE, share), (Columns.START_SEED, start_seed), (Columns.POLICY, policy)):
        if val is not None:
            dtype = np.asarray(Columns.VERDICT[key]).dtype
            out[key] = np.broadcast_to(np.asarray(val, dtype=dtype), (n,)).copy()
    return out


@tensorclass
class GraspRecord:
    pose: GraspPose
    object_qpos: torch.Tensor  # N,K object joint values (K = 1 for every DexTOG object)
    model_version: torch.Tensor  # N int64, -1 when no model produced the grasp
    metrics: TensorDict  # N: q1, pen_cm (NaN = not measured)
    verification: TensorDict  # N: success (int8 -1/0/1), share (float)
    hand: str
    object_id: str
    task: str
    text: str
    source: str

    @classmethod
    def create(cls, pose: GraspPose, *, hand: str, object_id: str | Sequence[str], task: str | Sequence[str],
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
                   task=per_grasp(task, "task"), text=per_grasp(text, "text"),
                   source=sources, batch_size=[n])

    def with_metric(self, name: str, value: torch.Tensor) -> GraspRecord:
        """A copy with ``metrics[name]`` set (N values); names are ``Columns.Q1`` / ``Columns.PEN_CM``."""
        if name not in (Columns.Q1, Columns.PEN_CM):
            raise ValueError(f"unknown metric {name!r}; metrics: {Columns.Q1}, {Columns.PEN_CM}")
        out = self.clone(recurse=False)
        out.metrics = self.metrics.clone(recurse=False).set(name, value)
        return out


def to_columns(rec: GraspRecord) -> dict[str, np.ndarray]:
    """A GraspRecord batch (one object) -> columns."""
    C = Columns
    n = rec.batch_size[0]
    nan = np.full(n, np.nan, dtype=np.float32)

    def metric(name):
        return rec.metrics[name].detach().cpu().numpy().astype(np.float32) if name in rec.metrics.keys() else nan

    if C.SUCCESS in rec.verification.keys():
        success = rec.verification[C.SUCCESS].detach().cpu().numpy().astype(np.int8)
    else:
        success = np.full(n, C.UNVERIFIED, dtype=np.int8)

    def verdict(name):
        v = C.VERDICT[name]
        if name in rec.verification.keys():
            return rec.verification[name].detach().cpu().numpy().astype(np.asarray(v).dtype)
        return np.full(n, v, dtype=np.asarray(v).dtype)

    tasks = list(rec.task)
    return {
        C.TRANS: rec.pose.trans.detach().cpu().numpy().astype(np.float32),
        C.ROT: rec.pose.rotation().detach().cpu().numpy().astype(np.float32),
        C.QPOS: rec.pose.qpos.detach().cpu().numpy().astype(np.float32),
        C.OBJECT_QPOS: rec.object_qpos.detach().cpu().numpy().astype(np.float32).reshape(n, -1),
        C.TASK: np.array(tasks, dtype=str), C.TEXT: np.array(list(rec.text), dtype=str),
        C.KIND: np.array([kind_of(t) for t in tasks], dtype=str),
        C.SOURCE: np.array(list(rec.source), dtype=str),
        C.Q1: metric(C.Q1), C.PEN_CM: metric(C.PEN_CM), C.SUCCESS: success,
        **{k: verdict(k) for k in C.VERDICT},
    }


def from_columns(cols: dict[str, np.ndarray], hand: str, object_id: str) -> GraspRecord:
    """Columns (one object) -> a GraspRecord; NaN metrics and unverified rows stay unset."""
    C = Columns
    rot = torch.from_numpy(np.asarray(cols[C.ROT], dtype=np.float32))
    pose = GraspPose(trans=torch.from_numpy(np.asarray(cols[C.TRANS], dtype=np.float32)), rot6d=matrix_to_rot6d(rot),
                     qpos=torch.from_numpy(np.asarray(cols[C.QPOS], dtype=np.float32)), batch_size=[len(rot)])
    rec = GraspRecord.create(pose, hand=hand, object_id=object_id, task=list(cols[C.TASK]), text=list(cols[C.TEXT]),
                             source=list(cols[C.SOURCE]),
                             object_qpos=torch.from_numpy(np.asarray(cols[C.OBJECT_QPOS], dtype=np.float32)))
    for key in (C.Q1, C.PEN_CM):
        if not np.isnan(cols[key]).all():
            rec = rec.with_metric(key, torch.from_numpy(np.asarray(cols[key], dtype=np.float32)))
    if (cols[C.SUCCESS] >= 0).any():
        rec.verification.set(C.SUCCESS, torch.from_numpy(np.asarray(cols[C.SUCCESS], dtype=np.int8)))
        cols = with_verdict_defaults(cols)
        for key, v in C.VERDICT.items():
            rec.verification.set(key, torch.from_numpy(np.asarray(cols[key], dtype=np.asarray(v).dtype).copy()))
    return rec
