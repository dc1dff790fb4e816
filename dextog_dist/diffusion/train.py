"""Training of the generative models (DexDiffu and the CVAE baseline), checkpoints and resume.

A checkpoint is a folder:
    model-<step>.safetensors  the weights ("model.*") and their EMA ("ema.*")
    optimizer-<step>.pt       optimiser state and the step counter (for --resume)
    meta.json                 {"format": "dextog-checkpoint", "version": 1, "kind", "hand",
                               "text_encoder", "text_dim", "config": {diffusion section}, "epoch",
                               "step", "files": {"model", "optimizer"}}
A save writes the step's files beside the previous ones, then meta.json (atomically), which
names them: the checkpoint is the set meta.json names, so a save cut off at any point leaves the
previous set whole. The files meta.json no longer names are removed after it. (Checkpoints
written before "files" existed hold model.safetensors and optimizer.pt; they load as before.)
Figures go to ``train_log.csv`` beside it (step, epoch, losses, lr, seconds) and to TensorBoard
when the ``tensorboard`` package is installed.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import time
from pathlib import Path

import torch

from dextog_dist.config import DiffusionConfig
from dextog_dist.errors import CheckpointError  # noqa: F401  (raised here; importers may name it from here)
from dextog_dist.io import (
    atomic_write_bytes,
    atomic_write_csv,
    atomic_write_text,
    read_document,
    tensorboard_writer,
)

CHECKPOINT_FORMAT = "dextog-checkpoint"
CHECKPOINT_VERSION = 1


MODEL_KINDS = ("dexdiffu", "cvae", "grasptta", "unidexgrasp")


def build_model(kind: str, hand, cfg: DiffusionConfig, text_dim: int):
    if kind == "dexdiffu":
        from dextog_dist.diffusion.model import DexDiffu

        return DexDiffu(hand, cfg, text_dim)
    if kind == "cvae":
        from dextog_dist.diffusion.cvae import GraspCVAE

        return GraspCVAE(hand, cfg, text_dim)
    if kind in ("grasptta", "unidexgrasp"):
        from dextog_dist.diffusion.baselines import GraspTTA, UniDexGrasp

        return (GraspTTA if kind == "grasptta" else UniDexGrasp)(hand, cfg, text_dim)
    raise ValueError(f"unknown model kind {kind!r}: use one of {MODEL_KINDS}")


def init_model(folder: str | Path, hand, cfg: DiffusionConfig, kind: str, text_encoder: str, text_dim: int):
    """A model to fine-tune: the EMA weights of the checkpoint in ``folder`` with the run's
    training, sampling and refinement settings (``cfg``) and the checkpoint's network and pose
    space. -> (model in train mode, the config to train it with). Refuses a checkpoint of another
    kind, hand or text encoder: its weights would not fit or would read other embeddings."""
    model, meta = load_checkpoint(folder, hand)
    if meta["kind"] != kind:
        raise CheckpointError(f"{folder}: a {meta['kind']} checkpoint, not {kind}")
    if meta["text_encoder"] != text_encoder or int(meta["text_dim"]) != text_dim:
        raise CheckpointError(f"{folder}: trained with text encoder {meta['text_encoder']!r} ({meta['text_dim']}-d), "
                              f"this run uses {text_encoder!r} ({text_dim}-d)")
    d = cfg.with_network_of(model.cfg)
    model.cfg = d
    return model.train(), d


def _ema(model, decay: float):
    """EMA of the weights with a warm-up: the decay is min(decay, (1 + n) / (10 + n)) after n
    updates, so a short run's average follows its weights instead of staying near the random
    initialisation (with a flat 0.999, 600 steps leave 55% of the initial weights in the EMA)."""
    from torch.optim.swa_utils import AveragedModel

    def update(ema_params, params, num_averaged):
        n = float(num_averaged)
        w = 1.0 - min(decay, (1.0 + n) / (10.0 + n))
        for e, p in zip(ema_params, params):
            if e.is_floating_point():
                e.lerp_(p, w)
            else:  # integer buffers (indices) are copied, not averaged
                e.copy_(p)

    return AveragedModel(model, multi_avg_fn=update, use_buffers=True)


LEGACY_FILES = {"model": "model.safetensors", "optimizer": "optimizer.pt"}


def save_checkpoint(folder: Path, model, ema, opt, meta: dict) -> Path:
    from safetensors.torch import save

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files = {"model": f"model-{int(meta['step']):08d}.safetensors", "optimizer": f"optimizer-{int(meta['step']):08d}.pt"}
    tensors = {f"model.{k}": v.detach().contiguous() for k, v in model.state_dict().items()}
    tensors.update({f"ema.{k}": v.detach().contiguous() for k, v in ema.module.state_dict().items()})
    atomic_write_bytes(folder / files["model"], save(tensors))
    buf = io.BytesIO()
    torch.save({"optimizer": opt.state_dict(), "step": meta["step"], "ema_n": ema.n_averaged}, buf)
    atomic_write_bytes(folder / files["optimizer"], buf.getvalue())
    atomic_write_text(folder / "meta.json", json.dumps({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
                                                        **meta, "files": files}, indent=2))
    for old in [*folder.glob("model-*.safetensors"), *folder.glob("optimizer-*.pt"),
                *(folder / f for f in LEGACY_FILES.values())]:
        if old.name not in files.values() and old.is_file():
            old.unlink()
    return folder


def checkpoint_files(folder: str | Path, meta: dict) -> dict[str, Path]:
    """The files of the set ``meta`` describes (legacy names for checkpoints without "files")."""
    files = meta.get("files", LEGACY_FILES)
    if not isinstance(files, dict) or set(files) != set(LEGACY_FILES):
        raise CheckpointError(f"{folder}/meta.json: files must name the model and optimizer files, got {files!r}")
    return {k: Path(folder) / str(v) for k, v in files.items()}


def read_meta(folder: str | Path) -> dict:
    folder = Path(folder)
    if not (folder / "meta.json").is_file():
        raise CheckpointError(f"{folder}: not a checkpoint (no meta.json)")
    meta = read_document(folder / "meta.json", CheckpointError, CHECKPOINT_FORMAT, CHECKPOINT_VERSION,
                         ("kind", "hand", "text_encoder", "text_dim", "config", "step"))
    weights = checkpoint_files(folder, meta)["model"]
    if not weights.is_file():
        raise CheckpointError(f"{folder}: {weights.name}, which meta.json names, is missing")
    return meta


def load_checkpoint(folder: str | Path, hand, use_ema: bool = True):
    """-> (model in eval mode, meta). Refuses a checkpoint trained for another hand."""
    from dextog_dist.config import _build

    meta = read_meta(folder)
    if meta["hand"] != hand.spec.name:
        raise CheckpointError(f"{folder}: trained for hand {meta['hand']!r}, not {hand.spec.name!r}")
    saved = dict(meta["config"])
    # Checkpoints written before diffusion.point_activation existed trained SiLU PointNets.
    saved.setdefault("point_activation", "silu")
    # ... in the object's base frame with rot6d unscaled (diffusion.trans_origin, rot_scale).
    saved.setdefault("trans_origin", "base")
    saved.setdefault("rot_scale", 1.0)
    cfg = _build(DiffusionConfig, saved, "diffusion")
    model = build_model(meta["kind"], hand, cfg, int(meta["text_dim"]))
    state = load_weights(folder, meta, "ema." if use_ema else "model.")
    missing, unexpected = model.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise CheckpointError(f"{folder}: weights do not match the model (missing {missing[:3]}, unexpected {unexpected[:3]})")
    return model.eval(), meta


def load_weights(folder: str | Path, meta: dict, prefix: str = "model.") -> dict:
    """The raw (``model.``) or averaged (``ema.``) weights of a checkpoint, as a state dict."""
    tensors = _load_tensors(checkpoint_files(folder, meta)["model"])
    return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}


def _load_tensors(path: Path) -> dict:
    from safetensors.torch import load_file

    try:
        return load_file(str(path))
    except Exception as e:  # a truncated or foreign file: safetensors' own errors name no file
        raise CheckpointError(f"{path}: unreadable weights ({type(e).__name__}: {e})") from e


def _check_resumable(out: Path, meta: dict, cfg: DiffusionConfig, kind: str) -> None:
    """--resume continues the same network: another kind or width would not load its weights."""
    if meta["kind"] != kind:
        raise CheckpointError(f"{out}: resuming a {meta['kind']} checkpoint as {kind}; use the same --kind, or --init")
    for f in DiffusionConfig.NETWORK_FIELDS:
        if f in meta["config"] and meta["config"][f] != getattr(cfg, f):
            raise CheckpointError(f"{out}: diffusion.{f} is {meta['config'][f]!r} in the checkpoint and "
                                  f"{getattr(cfg, f)!r} in this run; --resume keeps the checkpoint's network")


def epochs_for(n_grasps: int, batch: int, epochs: int, min_steps: int = 0) -> int:
    """``epochs``, raised so that training takes at least ``min_steps`` optimiser steps: with a
    handful of grasps an epoch is a single step, and a few dozen steps leave DexDiffu's samples
    nowhere near the objects."""
    per_epoch = max(1, n_grasps // max(1, min(batch, n_grasps)))
    return max(epochs, -(-min_steps // per_epoch))


def train(model, data, cfg: DiffusionConfig, out: str | Path, *, kind: str, text_encoder: str, resume: bool = False,
          seed: int = 0, progress: bool = True, epochs: int | None = None, log_every: int = 10,
          checkpoint_seconds: float = 60.0) -> dict:
    """Train ``model`` on a TrainingSet; checkpoint into ``out`` at the end of an epoch when
    ``checkpoint_seconds`` passed since the last one, and after the last epoch."""
    from tqdm import tqdm

    out = Path(out)
    epochs = cfg.epochs if epochs is None else epochs
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    ema = _ema(model, cfg.ema_decay)
    start_epoch, step, rows = 0, 0, []
    log_path = out / "train_log.csv"
    if resume and (out / "meta.json").is_file():
        meta = read_meta(out)
        _check_resumable(out, meta, cfg, kind)
        files = checkpoint_files(out, meta)
        tensors = _load_tensors(files["model"])
        model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
        ema.module.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("ema.")})
        if not files["optimizer"].is_file():
            raise CheckpointError(f"{out}: {files['optimizer'].name}, which meta.json names, is missing")
        st = torch.load(files["optimizer"], weights_only=False)
        opt.load_state_dict(st["optimizer"])
        ema.n_averaged.fill_(int(st["ema_n"]))
        start_epoch, step = int(meta["epoch"]), int(meta["step"])
        if log_path.is_file():
            rows = list(csv.DictReader(log_path.open()))
    if epochs <= 0:
        raise ValueError(f"train: epochs must be positive, got {epochs}")
    first_step = step
    writer = tensorboard_writer(out / "tensorboard")
    g = torch.Generator().manual_seed(seed + 7919 * start_epoch)
    n = len(data)
    bs = min(cfg.batch, n)
    per_epoch = max(1, n // bs)
    t0 = time.perf_counter()
    model.train()
    bar = tqdm(range(start_epoch, epochs), desc=f"train {kind}", unit="epoch", disable=not progress)
    last, saved = {}, time.perf_counter()
    for epoch in bar:
        perm = torch.randperm(n, generator=g)
        for b in range(per_epoch):
            idx = perm[b * bs:(b + 1) * bs]
            x0, cloud, text = data.batch(model, idx, g, cfg.rotate_z)
            losses = model.loss(x0, cloud, text, generator=g)
            opt.zero_grad(set_to_none=True)
            losses["loss"].backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            ema.update_parameters(model)
            step += 1
            last = {k: float(v.detach()) for k, v in losses.items()}
            if step % log_every == 0 or b == per_epoch - 1:
                row = {"step": step, "epoch": epoch, **last, "lr": cfg.lr, "seconds": round(time.perf_counter() - t0, 3)}
                rows.append(row)
                if writer is not None:
                    for k, v in last.items():
                        writer.add_scalar(k, v, step)
        bar.set_postfix(loss=f"{last.get('loss', float('nan')):.4f}")
        if epoch + 1 < epochs and time.perf_counter() - saved < checkpoint_seconds:
            continue
        saved = time.perf_counter()
        meta = {"kind": kind, "hand": model.hand.spec.name, "text_encoder": text_encoder, "text_dim": model.text_dim,
                "config": dataclasses.asdict(cfg), "epoch": epoch + 1, "step": step}
        save_checkpoint(out, model, ema, opt, meta)
        atomic_write_csv(log_path, rows)
    if writer is not None:
        writer.close()
    model.eval()
    # new_steps 0: the checkpoint had trained ``epochs`` already, and nothing was written.
    return {"steps": step, "new_steps": step - first_step, "seconds": time.perf_counter() - t0, **last}


