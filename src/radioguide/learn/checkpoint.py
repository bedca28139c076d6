"""Checkpoints of every registered method: written atomically, read ``weights_only``.

A checkpoint is a dict of tensors and plain values: ``format``, ``version``, ``method``,
``model_config`` (the method's config fields), ``model`` (state dict), optimiser and scheduler
states, ``step``, ``epoch``, ``batch_in_epoch`` and ``train_config``. Nothing in it is unpickled
beyond what ``weights_only`` allows, so a checkpoint from elsewhere cannot run code.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from torch import nn

from radioguide.errors import DataError
from radioguide.learn.networks import safe_torch_load
from radioguide.learn.registry import METHODS, build_method
from radioguide.utils.atomic import atomic_path

__all__ = ["CHECKPOINT_FORMAT", "KINDS", "load_checkpoint", "load_model", "save_checkpoint"]

CHECKPOINT_FORMAT = "radioguide-depth"  # also the segmentation networks, which share it
_VERSION = 1


def save_checkpoint(path: str | Path, model: nn.Module, **state: Any) -> None:
    """Write ``model`` (a registry method: its ``name`` and ``config``) and ``state`` atomically."""
    method: Any = model  # a method's name and config are plain attributes, not submodules
    payload = {"format": CHECKPOINT_FORMAT, "version": _VERSION, "method": method.name,
               "model_config": asdict(method.config), "model": model.state_dict(), **state}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read and check a checkpoint (on the CPU).

    Raises:
        DataError: If the file is missing, corrupt, or not a radioguide depth checkpoint.
    """
    p = Path(path)
    ckpt = safe_torch_load(p, "checkpoint")
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise DataError(f"{p} is not a radioguide depth checkpoint")
    if ckpt.get("version") != _VERSION:
        raise DataError(f"{p}: checkpoint version {ckpt.get('version')} is not supported")
    return ckpt


#: What a caller can need of a checkpoint: what such a model does, and what the error says of
#: one that does not (the methods that serve each kind are their registry rows' ``serves``).
KINDS = {"depth": ("gives depth", "it gives no depth"),
         "segmentation": ("segments tools", "it does not segment"),
         "sensing": ("finds the sensing area", "it is not a sensing-area detector")}


def load_model(path: str | Path, device: torch.device | str = "cpu", kind: str | None = None
               ) -> Any:
    """The trained method (depth or segmentation) from a checkpoint, in eval mode.

    Args:
        path: The checkpoint.
        device: Where to put the model.
        kind: What the caller needs (a key of :data:`KINDS`); None: any model.

    Raises:
        DataError: On an unreadable checkpoint, weights that do not fit the model, or a model
            of another kind than asked for.
    """
    ckpt = load_checkpoint(path)
    config = dict(ckpt["model_config"])
    if "weights_path" in config:
        config["weights_path"] = None  # the checkpoint holds every weight
    model = build_method(ckpt["method"], **config)
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as exc:
        raise DataError(f"{path}: weights do not fit a {ckpt['method']} model: "
                        f"{str(exc).splitlines()[0]}") from exc
    if kind is not None and kind not in METHODS[ckpt["method"]].serves:
        does, lacks = KINDS[kind]
        serving = ", ".join(n for n, spec in METHODS.items() if kind in spec.serves)
        raise DataError(f"{path} holds a {model.name} model; this needs one that {does} "
                        f"({serving}): {lacks}")
    return model.to(device).eval()
