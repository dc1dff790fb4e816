"""Training data for the generative models, read from datasets in the format of version 1.

Everything a batch needs is held in memory as tensors: per grasp the metric pose (trans, rot,
qpos), the index of its object and of its text; per object ``object_clouds`` surface clouds of
N1 points at rest (a different one is drawn for each grasp at each step: the re-sampling the
issue asks for, without re-sampling meshes in the loop); per distinct text its frozen
embedding. ``batch`` applies the random rotation about the vertical axis to the object cloud
and the grasp together and returns network-space poses.

Choice: clouds are taken at the rest state (object_qpos = 0). Every grasp the engine writes
so far is at rest; a grasp at another joint state would need its own clouds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from dextog_dist.dataset import DatasetError, read_dataset
from dextog_dist.records import Columns as C


@dataclass
class TrainingSet:
    grasps: TensorDict  # M: trans [3], rot [3,3], qpos [J], obj [], text []
    clouds: torch.Tensor  # O,K,N1,3
    text_emb: torch.Tensor  # U,E
    object_ids: list[str]
    texts: list[str]
    tasks: list[str]  # M task ids

    def __len__(self) -> int:
        return self.grasps.batch_size[0]

    def batch(self, model, idx: torch.Tensor, generator: torch.Generator, rotate_z: bool = True):
        """-> (x0 B,D network space, object clouds B,N1,3 in the network frame, text embeddings
        B,E): ``model.loss``'s inputs."""
        g = self.grasps[idx]
        B = len(idx)
        k = torch.randint(self.clouds.shape[1], (B,), generator=generator)
        cloud = self.clouds[g["obj"], k]
        rot, trans = g["rot"], g["trans"]
        if rotate_z:
            a = 2 * math.pi * torch.rand(B, generator=generator)
            c, s = a.cos(), a.sin()
            Rz = torch.zeros(B, 3, 3)
            Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1
            cloud = cloud @ Rz.transpose(1, 2)
            rot, trans = Rz @ rot, (Rz @ trans[..., None])[..., 0]
        from dextog_dist.pose import GraspPose

        x0, cloud = model.training_inputs(GraspPose.from_matrix(rot, trans, g["qpos"]), cloud)
        return x0, cloud, self.text_emb[g["text"]]


def object_clouds(obj, n_points: int, n_clouds: int) -> torch.Tensor:
    """K,N1,3: the clouds of an object at rest that a TrainingSet draws from (fixed seeds)."""
    return torch.stack([obj.surface_points(0.0, n_points, seed=1000 + k)[0][0] for k in range(n_clouds)])


def add_object(data: TrainingSet, obj) -> int:
    """Add an object (no grasps yet) to a TrainingSet in place; -> its index (the existing one
    if it is there already)."""
    if obj.id in data.object_ids:
        return data.object_ids.index(obj.id)
    data.clouds = torch.cat((data.clouds, object_clouds(obj, data.clouds.shape[2], data.clouds.shape[1])[None]))
    data.object_ids.append(obj.id)
    return len(data.object_ids) - 1


def training_set_from_columns(cols_by_object: dict[str, dict], objects: dict, encoder, n_points: int,
                              n_clouds: int) -> TrainingSet:
    """A TrainingSet from dataset-v1 columns per object id (``objects``: id -> ObjectModel)."""
    rows, clouds, object_ids, texts, task_of = [], [], [], [], []
    text_index: dict[str, int] = {}
    for oid, cols in cols_by_object.items():
        if not len(cols[C.TRANS]):
            continue
        obj = objects[oid]
        object_ids.append(oid)
        clouds.append(object_clouds(obj, n_points, n_clouds))
        oi = len(object_ids) - 1
        for i in range(len(cols[C.TRANS])):
            t = str(cols[C.TEXT][i])
            if t not in text_index:
                text_index[t] = len(texts)
                texts.append(t)
            rows.append((cols[C.TRANS][i], cols[C.ROT][i], cols[C.QPOS][i], oi, text_index[t]))
            task_of.append(str(cols[C.TASK][i]))
    if not rows:
        raise DatasetError("no grasps to train on")
    tr, rot, q, oi, ti = zip(*rows)
    grasps = TensorDict({"trans": torch.as_tensor(np.stack(tr), dtype=torch.float32),
                         "rot": torch.as_tensor(np.stack(rot), dtype=torch.float32),
                         "qpos": torch.as_tensor(np.stack(q), dtype=torch.float32),
                         "obj": torch.as_tensor(oi), "text": torch.as_tensor(ti)}, batch_size=[len(rows)])
    return TrainingSet(grasps, torch.stack(clouds), encoder.encode(texts), object_ids, texts, task_of)


def load_training_set(folders: list[str | Path], hand, encoder, n_points: int, n_clouds: int,
                      tasks: list[str] | None = None, sources: list[str] | None = None,
                      max_per_object: int | None = None, seed: int = 0) -> TrainingSet:
    """Grasps of the given datasets (optionally only some tasks / sources) for ``hand``.
    ``max_per_object``: at most that many grasps of each object from each dataset, a seeded
    random subset (an amplified set holds thousands per object and would drown the rest)."""
    if max_per_object is not None and max_per_object <= 0:
        raise ValueError(f"max_per_object must be positive, got {max_per_object}")
    rng = np.random.default_rng(seed)
    from dextog_dist.objects.model import ObjectModel

    cols_by_object: dict[str, dict] = {}
    objects: dict = {}
    for folder in folders:
        ds = read_dataset(folder)
        if ds.hand["name"] != hand.spec.name or list(ds.hand["joints"]) != list(hand.joint_names):
            raise DatasetError(f"{folder}: grasps are for hand {ds.hand['name']!r}, the model uses {hand.spec.name!r}")
        for o in ds.objects:
            cols = ds.grasps(o["id"])
            if not cols or not len(cols[C.TRANS]):
                continue
            keep = np.ones(len(cols[C.TRANS]), dtype=bool)
            if tasks is not None:
                keep &= np.isin(cols[C.TASK], tasks)
            if sources is not None:
                keep &= np.isin(cols[C.SOURCE], sources)
            if not keep.any():
                continue
            if max_per_object is not None and keep.sum() > max_per_object:
                chosen = rng.choice(np.flatnonzero(keep), max_per_object, replace=False)
                keep = np.zeros_like(keep)
                keep[chosen] = True
            part = {k: v[keep] for k, v in cols.items()}
            if o["id"] in cols_by_object:
                part = {k: np.concatenate([cols_by_object[o["id"]][k], v]) for k, v in part.items()}
            else:
                objects[o["id"]] = ObjectModel.load(ds.object_folder(o["id"]))
            cols_by_object[o["id"]] = part
    if not cols_by_object:
        raise DatasetError(f"no grasps in {[str(f) for f in folders]} for tasks={tasks} sources={sources}")
    return training_set_from_columns(cols_by_object, objects, encoder, n_points, n_clouds)
