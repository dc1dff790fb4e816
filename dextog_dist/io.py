"""Crash-safe file output.

Every file the project writes goes through these helpers: the bytes land in a temporary file in
the destination folder and are renamed into place, so a crash or a bad input never leaves a
half-written file and never destroys the previous version.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file normal permissions
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a scratch folder that becomes ``path`` only if the block finishes.

    When another process published ``path`` first (a race on a shared cache), its copy is kept
    and ours is dropped: both were built from the same inputs.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's 0700 would publish a folder only its owner can read
    try:
        yield tmp
        try:
            os.rename(tmp, path)
        except OSError:
            if not path.is_dir():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def cache_root() -> Path:
    """Folder for generated assets: ``$DEXTOG_CACHE`` or ``~/.cache/dextog_dist``."""
    env = os.environ.get("DEXTOG_CACHE")
    root = Path(env) if env else Path.home() / ".cache" / "dextog_dist"
    root.mkdir(parents=True, exist_ok=True)
    return root


def yaml_load(text: str):
    """yaml.safe_load that refuses a key given twice in one mapping (PyYAML keeps the last one
    silently, so a doubled key in a config would drop the first value unseen)."""
    import yaml

    class _Strict(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"key {key!r} given twice", key_node.start_mark)
            seen.add(key)
        return loader.construct_mapping(node, deep)

    _Strict.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    return yaml.load(text, Loader=_Strict)


def read_document(path: str | os.PathLike, error: type[Exception], fmt: str | None = None,
                  version: int | None = None, required: tuple[str, ...] = ()) -> dict:
    """Read a JSON (``.json``) or YAML file that must be a mapping; optionally check its
    ``format`` and ``version`` fields and required keys. Every problem raises ``error`` with the
    path in the message."""
    import json

    import yaml

    path = Path(path)
    if not path.is_file():
        raise error(f"file not found: {path}")
    try:
        doc = json.loads(path.read_text()) if path.suffix == ".json" else yaml_load(path.read_text())
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        raise error(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'}: {' '.join(str(e).split())}") from e
    if not isinstance(doc, dict):
        raise error(f"{path}: the top level must be a mapping")
    if fmt is not None and doc.get("format") != fmt:
        raise error(f"{path}: format {doc.get('format')!r}, expected {fmt!r}")
    if version is not None and doc.get("version") != version:
        raise error(f"{path}: version {doc.get('version')!r}; this reader reads version {version}")
    missing = [k for k in required if k not in doc]
    if missing:
        raise error(f"{path}: missing keys {missing}")
    return doc


def atomic_write_csv(path: str | os.PathLike, rows: list[dict]) -> Path | None:
    """Rows of figures as CSV (header = every key in first-seen order; a row lacking a key
    leaves it empty), written atomically; nothing is written for no rows."""
    import csv
    import io

    if not rows:
        return None
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
    w.writeheader()
    w.writerows(rows)
    return atomic_write_text(path, buf.getvalue())


def tensorboard_writer(folder: Path):
    """A TensorBoard SummaryWriter on ``folder``, or None when tensorboard is not installed (it
    is optional: every long job also writes its figures to CSV)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(folder))


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV log (as ``atomic_write_csv`` writes them), integers and floats parsed."""
    import csv

    def parse(v):
        for kind in (int, float):
            try:
                return kind(v)
            except (TypeError, ValueError):
                pass
        return v

    with Path(path).open() as f:
        return [{k: parse(v) for k, v in row.items()} for row in csv.DictReader(f)]
