"""Checkpoints: state dicts via ``torch.save`` plus JSON for everything else; no pickled objects.

Layout of a run folder::

    <out>/checkpoints/epoch-0003/   model.pt, optimizer.pt (state dicts), checkpoint.json
                                    (full TrainConfig, model args, feature description, epoch,
                                    loss history), tokenizer/ (save_pretrained)
    <out>/checkpoints/last.json     {"path": "epoch-0003", "epoch": 3}

Each epoch folder is written under a temporary name and renamed into place, and
``last.json`` is replaced atomically after it, so a crash never leaves ``last`` pointing at a
half-written checkpoint. Loading uses ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from qagen.plumbing.fileio import atomic_path, read_json, write_json

from .config import SHAPE_FIELDS, TrainConfig
from .model import FrameT5, from_model_args
from .tokenizer import load_tokenizer

KEEP = 2  # epoch folders kept; older ones are deleted once ``last`` moves past them


@dataclass
class Checkpoint:
    path: Path
    config: TrainConfig
    model: FrameT5
    tokenizer: Any
    features: dict[str, Any]
    epoch: int
    history: list[dict[str, Any]]
    optimizer_state: dict[str, Any] | None


def save_checkpoint(
    out: str | Path,
    model: FrameT5,
    optimizer: torch.optim.Optimizer | None,
    cfg: TrainConfig,
    tokenizer,
    features: dict[str, Any],
    epoch: int,
    history: list[dict[str, Any]],
) -> Path:
    root = Path(out) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    name = f"epoch-{epoch:04d}"
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=root))
    try:
        with atomic_path(tmp / "model.pt") as p:
            torch.save(model.state_dict(), p)
        if optimizer is not None:
            with atomic_path(tmp / "optimizer.pt") as p:
                torch.save(optimizer.state_dict(), p)
        tokenizer.save_pretrained(str(tmp / "tokenizer"))
        write_json(
            tmp / "checkpoint.json",
            {
                "config": cfg.to_dict(),
                "model_args": model.model_args(),
                "features": features,
                "epoch": epoch,
                "history": history,
            },
        )
        final = root / name
        if final.exists():  # re-saving an epoch (e.g. a rerun into the same folder)
            shutil.rmtree(final)
        tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    write_json(root / "last.json", {"path": name, "epoch": epoch})
    for old in sorted(root.glob("epoch-*"))[:-KEEP]:
        if old.name != name:
            shutil.rmtree(old)
    return final


def resolve(path: str | Path) -> Path:
    """A run folder (→ its last checkpoint) or an epoch folder."""
    path = Path(path)
    if (path / "checkpoint.json").exists():
        return path
    last = path / "checkpoints" / "last.json"
    if last.exists():
        return path / "checkpoints" / read_json(last)["path"]
    raise FileNotFoundError(f"{path}: no checkpoint (neither checkpoint.json nor checkpoints/last.json)")


def load_checkpoint(path: str | Path, with_optimizer: bool = False) -> Checkpoint:
    path = resolve(path)
    meta = read_json(path / "checkpoint.json")
    for key in ("config", "model_args", "features", "epoch"):
        if key not in meta:
            raise ValueError(f"{path / 'checkpoint.json'}: field {key!r} missing")
    model = from_model_args(meta["model_args"])
    model.load_state_dict(torch.load(path / "model.pt", map_location="cpu", weights_only=True))
    opt = None
    if with_optimizer and (path / "optimizer.pt").exists():
        opt = torch.load(path / "optimizer.pt", map_location="cpu", weights_only=True)
    return Checkpoint(
        path,
        TrainConfig.from_dict(meta["config"]),
        model,
        load_tokenizer(path / "tokenizer"),
        meta["features"],
        int(meta["epoch"]),
        list(meta.get("history", [])),
        opt,
    )


def check_resumable(saved: TrainConfig, new: TrainConfig) -> None:
    """A resumed run may extend epochs or change lr / batch size, never what shapes the weights."""
    for f in SHAPE_FIELDS:
        a, b = getattr(saved, f), getattr(new, f)
        if a != b:
            raise ValueError(f"--resume: {f} is {b!r} but the checkpoint was trained with {a!r}")
