"""The shared replay store of the closed loop: every grasp record the engine produces, indexed by
object, task, source and verification status, durable on disk.

Choice: a store of our own over the dataset-v1 columns rather than TorchRL's ReplayBuffer. The
loop needs queries by object / task / source / status, status updates when a verifier answers,
idempotent adds (a retried or resumed sampler must not duplicate records) and an export to the
dataset format; TorchRL's buffers (with LazyMemmapStorage) give durable sampling storage but
none of those, so they would sit under an index we would write anyway.

Durability: ``add`` and ``set_success`` append one segment file (npz, written atomically) to
``root/segments`` before they return, so anything acknowledged survives a crash of the store or
the driver; opening the store replays the segments in order. Records are keyed by a uid (hash
of object id, task and the pose bytes): adding a record already present is a no-op.
Backpressure: ``pending`` counts candidates not verified yet; producers wait while it exceeds
the configured bound.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np

from dextog_dist.io import atomic_write_bytes
from dextog_dist.records import Columns as C, with_verdict_defaults

COLUMNS = C.ALL  # a record as the store keeps it: the dataset columns (+ its uid)


def record_uids(object_id: str, cols: dict[str, np.ndarray]) -> np.ndarray:
    n = len(cols[C.TRANS])
    out = []
    for i in range(n):
        h = hashlib.sha1(object_id.encode())
        h.update(str(cols[C.TASK][i]).encode())
        for k in (C.TRANS, C.ROT, C.QPOS):
            h.update(np.ascontiguousarray(cols[k][i], dtype=np.float32).tobytes())
        out.append(h.hexdigest()[:20])
    return np.array(out, dtype=str)


class GraspStore:
    def __init__(self, root: str | Path):
        self.root = Path(root)
        (self.root / "segments").mkdir(parents=True, exist_ok=True)
        self._cols: dict[str, dict[str, np.ndarray]] = {}  # object id -> columns (+ uid)
        self._uid_index: dict[str, tuple[str, int]] = {}
        self._seq = 0
        self.quarantined: list[dict] = []  # segments set aside on opening: {file, error}
        for path in sorted((self.root / "segments").glob("*.npz")):
            try:
                self._seq = max(self._seq, int(path.stem.split("_")[0]) + 1)
                self._apply(path)
            except Exception as e:  # a damaged segment (truncated, foreign): set it aside, replay the rest
                self._quarantine(path, e)

    def _quarantine(self, path: Path, error: Exception) -> None:
        """Move an unreadable segment to ``root/quarantine`` (kept for inspection, never replayed
        again) and remember it: the records it held are lost to this store."""
        import warnings

        dest = self.root / "quarantine" / path.name
        dest.parent.mkdir(parents=True, exist_ok=True)
        path.replace(dest)
        self.quarantined.append({"file": str(dest), "error": f"{type(error).__name__}: {error}"})
        warnings.warn(f"store {self.root}: segment {path.name} is unreadable ({type(error).__name__}); "
                      f"moved to {dest}, the rest replayed", stacklevel=3)

    # ------------------------------------------------------------------ persistence
    def _write_segment(self, kind: str, arrays: dict[str, np.ndarray]) -> None:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(self.root / "segments" / f"{self._seq:08d}_{kind}.npz", buf.getvalue())
        self._seq += 1

    def _apply(self, path: Path) -> None:
        with np.load(path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        if path.stem.endswith("_add"):  # segments written before the verdict columns get their defaults
            self._insert(str(a["object_id"]), with_verdict_defaults({k: a[k] for k in (*COLUMNS, C.UID) if k in a}))
        elif path.stem.endswith("_success"):
            self._set(a[C.UID], a[C.SUCCESS], a.get(C.SOURCE), {k: a[k] for k in C.VERDICT if k in a})

    def _insert(self, object_id: str, cols: dict[str, np.ndarray]) -> np.ndarray:
        keep = np.array([u not in self._uid_index for u in cols[C.UID]], dtype=bool)
        _, first = np.unique(cols[C.UID], return_index=True)  # within one batch, the first copy
        mask = np.zeros(len(keep), bool)
        mask[first] = True
        keep &= mask
        if not keep.any():
            return np.array([], dtype=str)
        new = {k: v[keep] for k, v in cols.items()}
        new[C.SOURCE] = new[C.SOURCE].astype("<U16")  # room for "verified" (numpy strings are fixed-width)
        old = self._cols.get(object_id)
        base = 0 if old is None else len(old[C.UID])
        self._cols[object_id] = new if old is None else {k: np.concatenate([old[k], new[k]]) for k in old}
        for i, u in enumerate(new[C.UID]):
            self._uid_index[str(u)] = (object_id, base + i)
        return new[C.UID]

    def _set(self, uids, success, source=None, verdict: dict | None = None) -> None:
        for j, u in enumerate(uids):
            where = self._uid_index.get(str(u))
            if where is None:
                continue
            oid, i = where
            self._cols[oid][C.SUCCESS][i] = success[j]
            for k, v in (verdict or {}).items():
                self._cols[oid][k][i] = v[j]
            if source is not None and str(source[j]):
                self._cols[oid][C.SOURCE][i] = source[j]

    # ------------------------------------------------------------------ API
    def add(self, object_id: str, cols: dict[str, np.ndarray]) -> int:
        """Persist then index records of one object (dataset-v1 columns); returns how many were
        new (duplicates of stored records are skipped)."""
        return len(self.insert(object_id, cols))

    def insert(self, object_id: str, cols: dict[str, np.ndarray]) -> np.ndarray:
        """``add`` returning the uids of the records that were new, in input order (the driver
        sends exactly those to the verifiers)."""
        cols = with_verdict_defaults(cols)
        missing = [k for k in COLUMNS if k not in cols]
        if missing:
            raise ValueError(f"store.add: columns {missing} missing")
        n = len(cols[C.TRANS])
        if n == 0:
            return np.array([], dtype=str)
        cols = {k: np.asarray(cols[k]) for k in COLUMNS}
        cols[C.UID] = record_uids(object_id, cols)
        fresh = np.array([u not in self._uid_index for u in cols[C.UID]], dtype=bool)
        if not fresh.any():
            return np.array([], dtype=str)
        cols = {k: v[fresh] for k, v in cols.items()}
        self._write_segment("add", {**cols, "object_id": np.array(object_id)})
        return self._insert(object_id, cols)

    def set_success(self, uids, success, verified_source: bool = True, verdict: dict | None = None) -> None:
        """Record verification results (1 / 0) and, in ``verdict``, how they were reached
        (``share``, ``start_seed``, ``policy`` per grasp); successful records become source
        ``verified``."""
        uids = np.asarray(uids, dtype=str)
        success = np.asarray(success, dtype=np.int8)
        verdict = {k: np.asarray(v, dtype=np.asarray(C.VERDICT[k]).dtype) for k, v in (verdict or {}).items()}
        source = np.where(success == 1, "verified", "") if verified_source else np.full(len(uids), "")
        self._write_segment("success", {C.UID: uids, C.SUCCESS: success, C.SOURCE: source.astype(str), **verdict})
        self._set(uids, success, source, verdict)

    def query(self, object_id: str | None = None, task: str | None = None, source: str | None = None,
              kind: str | None = None, status: int | None = None) -> dict[str, dict[str, np.ndarray]]:
        """Columns per object of the records matching every given field (status: -1, 0, 1)."""
        out = {}
        for oid, cols in self._cols.items():
            if object_id is not None and oid != object_id:
                continue
            m = np.ones(len(cols[C.UID]), bool)
            for key, val in ((C.TASK, task), (C.SOURCE, source), (C.KIND, kind), (C.SUCCESS, status)):
                if val is not None:
                    m &= cols[key] == val
            if m.any():
                out[oid] = {k: v[m] for k, v in cols.items()}
        return out

    def pending(self) -> int:
        """Task-oriented candidates awaiting verification (the backpressure measure)."""
        return sum(int(((c[C.SUCCESS] == -1) & (c[C.KIND] == "task_oriented")).sum()) for c in self._cols.values())

    def counts(self) -> dict:
        """{source: {task: n}}, the verified successes per task, and the segments set aside as
        unreadable when the store was opened (their records are lost)."""
        out: dict = {"total": 0, "by_source": {}, "verified_success": {}, "quarantined": list(self.quarantined)}
        for cols in self._cols.values():
            out["total"] += len(cols[C.UID])
            for s, t, ok in zip(cols[C.SOURCE], cols[C.TASK], cols[C.SUCCESS]):
                out["by_source"].setdefault(str(s), {}).setdefault(str(t), 0)
                out["by_source"][str(s)][str(t)] += 1
                if ok == 1:
                    out["verified_success"][str(t)] = out["verified_success"].get(str(t), 0) + 1
        return out

    def __len__(self) -> int:
        return sum(len(c[C.UID]) for c in self._cols.values())
