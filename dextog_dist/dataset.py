"""The dataset format, version 1: a self-contained folder any tool can check without this code.

    manifest.json          {"format": "dextog-dataset", "version": 1,
                            "hand": {"name", "urdf": "hand/hand.urdf", "root_link", "joints": [...]},
                            "objects": [{"id", "family", "urdf": "objects/<id>/object.urdf",
                                         "parts": "objects/<id>/parts.json", "split": "seen"|"unseen"}],
                            "tasks": [...]}
    hand/                  hand.urdf, hand_novisual.urdf, meshes/ (paths relative to the URDF)
    objects/<id>/          the object folder (URDF, meshes, parts.json)
    grasps/<id>.npz        N rows: trans [N,3] m and rot [N,3,3], the hand root link pose in the
                           object base frame; qpos [N,J] rad (manifest joint order); object_qpos
                           [N,K]; task, text, kind ("task_agnostic" | "task_oriented"), source
                           ("analytic" | "rule" | "amplified" | "verified"); q1, pen_cm (NaN:
                           not measured); success (-1 unknown, 0, 1); share (success share
                           over the verification's k starts, NaN: not verified), start_seed (the
                           first of its k start seeds, -1), policy (-2 not verified, -1 the
                           scripted controller, else the task's PPO policy version); files
                           written before 2026-12-22 lack the last three and read as unverified

Every file is written atomically and the manifest last; a dataset folder is published by a
rename, so readers never see half a dataset. ``read_dataset`` validates names, shapes, values and
the version, and names the file and field of any problem.
"""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dextog_dist import __version__
from dextog_dist.errors import AssetError
from dextog_dist.io import atomic_directory, atomic_write_bytes, atomic_write_text, read_document
from dextog_dist.records import Columns, GraspRecord, Provenance, from_columns, with_verdict_defaults

FORMAT = "dextog-dataset"
VERSION = 1
KINDS = Columns.KINDS
SOURCES = Provenance.ALL
SPLITS = ("seen", "unseen")


class DatasetError(AssetError):
    """A dataset folder or file is missing, truncated, mislabelled or of an unknown version."""


# ---------------------------------------------------------------------------------- writing
def _copy_urdf_with_meshes(src: Path, dst_dir: Path, name: str) -> None:
    """Copy a URDF and every mesh it names into dst_dir, with relative paths."""
    root = ET.parse(src).getroot()
    (dst_dir / "meshes").mkdir(parents=True, exist_ok=True)
    seen: dict[Path, str] = {}
    for m in root.iter("mesh"):
        fn = Path(m.get("filename").removeprefix("file://"))
        p = (fn if fn.is_absolute() else src.parent / fn).resolve()
        if p not in seen:
            stem = f"{len(seen):03d}_{p.name}"
            shutil.copyfile(p, dst_dir / "meshes" / stem)
            seen[p] = stem
        m.set("filename", f"meshes/{seen[p]}")
    atomic_write_text(dst_dir / name, '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")


def _npz_bytes(cols: dict[str, np.ndarray]) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **cols)
    return buf.getvalue()


def write_dataset(root: str | Path, hand, objects: list[tuple[object, str]], grasps: dict[str, dict[str, np.ndarray]],
                  tasks: list[str], overwrite: bool = False) -> Path:
    """Write a complete dataset folder. ``objects``: (ObjectModel, split); ``grasps``: id -> columns.

    The folder is assembled beside ``root`` and renamed into place, so a crash leaves either the
    previous dataset or the new one, never a mixture.
    """
    root = Path(root)
    if root.exists() and not overwrite:
        raise DatasetError(f"{root} exists; pass overwrite=True to replace it")
    if root.exists() and not is_dataset(root):
        raise DatasetError(f"{root} exists and is not a dataset (no {FORMAT} manifest.json): overwriting replaces "
                           "only a dataset folder; choose another output")
    ids = [o.id for o, _ in objects]
    if len(set(ids)) != len(ids):
        raise DatasetError("duplicate object ids in a dataset")
    unknown = sorted(set(grasps) - set(ids))
    if unknown:
        raise DatasetError(f"grasps for objects not in the dataset: {unknown}")
    staging = root.with_name(root.name + ".new")
    # What an interrupted write of this folder left beside it (this writer's own names only).
    for stale in [staging, *root.parent.glob(f".{staging.name}.*")] if root.parent.is_dir() else []:
        if stale.is_dir():
            shutil.rmtree(stale)
    with atomic_directory(staging) as tmp:
        _copy_urdf_with_meshes(hand.asset.urdf, tmp / "hand", "hand.urdf")
        _copy_urdf_with_meshes(hand.asset.urdf_novisual, tmp / "hand", "hand_novisual.urdf")
        entries = []
        for obj, split in objects:
            if split not in SPLITS:
                raise DatasetError(f"object {obj.id}: split must be one of {SPLITS}, got {split!r}")
            shutil.copytree(obj.folder, tmp / "objects" / obj.id)
            # "grasps": the row count of grasps/<id>.npz, so a reader can tell a deleted file
            # from an object without grasps (datasets written before it lack the key).
            entries.append({"id": obj.id, "family": obj.family, "urdf": f"objects/{obj.id}/object.urdf",
                            "parts": f"objects/{obj.id}/parts.json", "split": split,
                            "grasps": int(len(grasps[obj.id][Columns.TRANS])) if obj.id in grasps else 0})
        (tmp / "grasps").mkdir()
        manifest = {"format": FORMAT, "version": VERSION, "created_by": f"dextog_dist {__version__}",
                    "hand": {"name": hand.spec.name, "urdf": "hand/hand.urdf", "root_link": hand.spec.root_link,
                             "joints": list(hand.joint_names)},
                    "objects": entries, "tasks": list(tasks)}
        limits = (hand.joint_lower.cpu().numpy(), hand.joint_upper.cpu().numpy())  # read from the same URDF
        for oid, cols in grasps.items():
            _validate_columns(cols, manifest, f"grasps for {oid}")
            _validate_values(cols, limits, f"grasps for {oid}")
            atomic_write_bytes(tmp / "grasps" / f"{oid}.npz", _npz_bytes(cols))
        atomic_write_text(tmp / "manifest.json", json.dumps(manifest, indent=1) + "\n")  # last
    if root.exists():
        old = root.with_name(root.name + ".old")
        root.rename(old)
        staging.rename(root)
        shutil.rmtree(old)
    else:
        staging.rename(root)
    return root


def is_dataset(root: str | Path) -> bool:
    """Whether ``root`` holds a dataset of this format (its manifest names the format)."""
    path = Path(root) / "manifest.json"
    try:
        return path.is_file() and json.loads(path.read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def check_output(out: str | Path, *inputs: str | Path) -> None:
    """Refuse an output folder that is one of the inputs or contains or lies inside one: writing
    it would replace what the command reads."""
    o = Path(out).resolve()
    for i in inputs:
        i = Path(i).resolve()
        if o == i or i in o.parents or o in i.parents:
            raise DatasetError(f"--out {out} would overwrite the input {i}; choose another output folder")


# Values a grasp row cannot plausibly hold: a hand root more than this far from the object's
# frame (metres), joints beyond their limits by more than this (radians; the simulator's own slack).
MAX_TRANS_M = 1.0
JOINT_TOLERANCE = 0.05


def _joint_limits(urdf: Path, names: list[str]) -> tuple[np.ndarray, np.ndarray] | None:
    """(lower, upper) of the named joints from the dataset's hand URDF, or None if it lacks one."""
    try:
        joints = {j.get("name"): j.find("limit") for j in ET.parse(urdf).getroot().iter("joint")}
    except (OSError, ET.ParseError):
        return None
    if not all(joints.get(n) is not None for n in names):
        return None
    lo = np.array([float(joints[n].get("lower", "-inf")) for n in names])
    hi = np.array([float(joints[n].get("upper", "inf")) for n in names])
    return lo, hi


def _validate_values(cols: dict, limits, where: str) -> None:
    """Finite is not enough: refuse rows no grasp can have (joints far outside their limits,
    a hand metres away, Q1 outside [0, 1], negative penetration)."""
    n = len(cols[Columns.TRANS])
    if not n:
        return
    far = np.linalg.norm(np.asarray(cols[Columns.TRANS], dtype=np.float64), axis=1)
    if (far > MAX_TRANS_M).any():
        r = int(np.argmax(far))
        raise DatasetError(f"{where}: trans of row {r} is {far[r]:.3g} m from the object (more than {MAX_TRANS_M} m)")
    if limits is not None:
        q = np.asarray(cols[Columns.QPOS], dtype=np.float64)
        lo, hi = limits
        bad = (q < lo - JOINT_TOLERANCE) | (q > hi + JOINT_TOLERANCE)
        if bad.any():
            r, j = map(int, np.argwhere(bad)[0])
            raise DatasetError(f"{where}: qpos of row {r}, joint {j}, is {q[r, j]:.4g} rad, outside its limits "
                               f"[{lo[j]:.3f}, {hi[j]:.3f}]")
    q1 = np.asarray(cols[Columns.Q1], dtype=np.float64)
    if (~np.isnan(q1) & ((q1 < 0) | (q1 > 1) | ~np.isfinite(q1))).any():
        raise DatasetError(f"{where}: q1 must be in [0, 1] or NaN (not measured)")
    pen = np.asarray(cols[Columns.PEN_CM], dtype=np.float64)
    if (~np.isnan(pen) & ((pen < 0) | ~np.isfinite(pen))).any():
        raise DatasetError(f"{where}: pen_cm must be >= 0 and finite, or NaN (not measured)")


# ---------------------------------------------------------------------------------- reading
def _validate_columns(cols: dict, manifest: dict, where: str) -> int:
    cols.update(with_verdict_defaults(cols))  # files written before the verdict columns
    missing = [k for k in Columns.ALL if k not in cols]
    if missing:
        raise DatasetError(f"{where}: missing fields {missing}")
    n = len(cols["trans"])
    J = len(manifest["hand"]["joints"])
    want = {"trans": (n, 3), "rot": (n, 3, 3), "qpos": (n, J)}
    for k, ndim in Columns.FLOAT.items():
        a = np.asarray(cols[k])
        if a.ndim != ndim or len(a) != n or not np.issubdtype(a.dtype, np.floating):
            raise DatasetError(f"{where}: {k} must be a float array of {ndim} dims and {n} rows, "
                               f"got {a.dtype} {a.shape}")
        if k in want and a.shape != want[k]:
            raise DatasetError(f"{where}: {k} has shape {a.shape}, expected {want[k]}")
        if k in ("trans", "rot", "qpos", "object_qpos") and not np.isfinite(a).all():
            raise DatasetError(f"{where}: {k} has non-finite values")
    rot = np.asarray(cols["rot"], dtype=np.float64)
    if n and np.abs(rot @ rot.transpose(0, 2, 1) - np.eye(3)).max() > 1e-4:
        raise DatasetError(f"{where}: rot is not a rotation matrix in every row")
    for k in Columns.STR:
        a = np.asarray(cols[k])
        if a.shape != (n,) or a.dtype.kind != "U":
            raise DatasetError(f"{where}: {k} must be {n} strings, got {a.dtype} {a.shape}")
    for k, allowed in (("kind", KINDS), ("source", SOURCES), ("task", tuple(manifest["tasks"]))):
        bad = sorted(set(np.asarray(cols[k]).tolist()) - set(allowed))
        if bad:
            raise DatasetError(f"{where}: {k} has values {bad} outside {list(allowed)}")
    s = np.asarray(cols["success"])
    if s.shape != (n,) or not np.issubdtype(s.dtype, np.integer) or not np.isin(s, (-1, 0, 1)).all():
        raise DatasetError(f"{where}: success must be {n} integers in -1, 0, 1")
    share = np.asarray(cols[Columns.SHARE])
    if share.shape != (n,) or not np.issubdtype(share.dtype, np.floating) \
            or (~np.isnan(share) & ((share < 0) | (share > 1))).any():
        raise DatasetError(f"{where}: share must be {n} floats in [0, 1] or NaN (not verified)")
    for k, low in ((Columns.START_SEED, -1), (Columns.POLICY, Columns.NOT_VERIFIED)):
        a = np.asarray(cols[k])
        if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer) or (a < low).any():
            raise DatasetError(f"{where}: {k} must be {n} integers >= {low}")
    return n


@dataclass
class Dataset:
    root: Path
    manifest: dict
    _limits: tuple | None = None  # (the hand's joint limits or None,), read once

    @property
    def hand(self) -> dict:
        return self.manifest["hand"]

    @property
    def objects(self) -> list[dict]:
        return self.manifest["objects"]

    def object_folder(self, object_id: str) -> Path:
        return self.root / "objects" / object_id

    def grasps(self, object_id: str) -> dict[str, np.ndarray]:
        if object_id not in {o["id"] for o in self.objects}:
            raise DatasetError(f"{self.root}: no object {object_id!r} in the manifest")
        path = self.root / "grasps" / f"{object_id}.npz"
        entry = next(o for o in self.objects if o["id"] == object_id)
        if not path.is_file():
            if entry.get("grasps", 0):
                raise DatasetError(f"{path} is missing: the manifest lists {entry['grasps']} grasps of {object_id}")
            return {}
        try:
            with np.load(path, allow_pickle=False) as z:
                cols = {k: z[k] for k in z.files}
        except Exception as e:  # zipfile / format errors of a truncated file
            raise DatasetError(f"{path}: unreadable ({type(e).__name__}: {e})") from e
        n = _validate_columns(cols, self.manifest, str(path))
        if "grasps" in entry and entry["grasps"] != n:
            raise DatasetError(f"{path}: {n} rows, the manifest lists {entry['grasps']}")
        if self._limits is None:
            self._limits = (_joint_limits(self.root / self.hand["urdf"], list(self.hand["joints"])),)
        _validate_values(cols, self._limits[0], str(path))
        return cols

    def records(self, object_id: str) -> GraspRecord | None:
        cols = self.grasps(object_id)
        return from_columns(cols, self.hand["name"], object_id) if cols and len(cols["trans"]) else None


def read_dataset(root: str | Path, check_grasps: bool = True) -> Dataset:
    root = Path(root)
    path = root / "manifest.json"
    if not path.is_file():
        raise DatasetError(f"{root}: no manifest.json (not a dataset folder)")
    manifest = read_document(path, DatasetError, FORMAT, VERSION, ("hand", "objects", "tasks"))
    hand = manifest["hand"]
    if not isinstance(hand.get("joints"), list) or not all(isinstance(j, str) for j in hand["joints"]):
        raise DatasetError(f"{path}: hand.joints must be a list of joint names")
    if not (root / hand.get("urdf", "")).is_file():
        raise DatasetError(f"{path}: hand URDF {hand.get('urdf')!r} is missing")
    for o in manifest["objects"]:
        for key in ("id", "family", "urdf", "parts", "split"):
            if key not in o:
                raise DatasetError(f"{path}: an object entry lacks {key!r}: {o}")
        if o["split"] not in SPLITS:
            raise DatasetError(f"{path}: object {o['id']}: split {o['split']!r} not in {SPLITS}")
        for key in ("urdf", "parts"):
            if not (root / o[key]).is_file():
                raise DatasetError(f"{path}: object {o['id']}: {o[key]} is missing")
    ds = Dataset(root, manifest)
    if check_grasps:
        for o in manifest["objects"]:
            ds.grasps(o["id"])
    return ds
