"""ONNX export of any network, and ONNX Runtime sessions on the CPU.

The deployable graphs (depth, tool probability, sensing point) are written with
:func:`export_module`; :func:`onnx_session` opens one for inference. :data:`BACKENDS` are the
inference backends every predictor takes.
"""

from __future__ import annotations

import contextlib
import io
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import nn

from radioguide.errors import ConfigError
from radioguide.utils.atomic import atomic_path

__all__ = ["BACKENDS", "check_backend", "export_module", "onnx_session"]

BACKENDS = ("torch", "onnx")


def check_backend(backend: str) -> None:
    """Raise :class:`~radioguide.errors.ConfigError` unless ``backend`` is in :data:`BACKENDS`."""
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; choose from {list(BACKENDS)}")


def export_module(module: nn.Module, example: torch.Tensor, path: str | Path,
                  output_name: str) -> Path:
    """Write ``module`` as ONNX (input ``images``, one output), atomically.

    Returns:
        The file written.
    """
    out = Path(path)
    with (atomic_path(out) as tmp, warnings.catch_warnings(),
          contextlib.redirect_stdout(io.StringIO())):  # the exporter prints its progress
        warnings.simplefilter("ignore")
        torch.onnx.export(module.eval(), (example,), str(tmp), input_names=["images"],
                          output_names=[output_name], dynamo=True, verbose=False,
                          optimize=True)
    return out


def onnx_session(path: str | Path) -> Any:
    """An ONNX Runtime inference session of ``path`` on the CPU."""
    import onnxruntime

    return onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
