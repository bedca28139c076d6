"""Deploying a tool segmenter (SDSNet or the U-Net): ONNX export and a mask predictor.

:class:`ToolProbability` is the deployable graph: RGB left images in [0, 1] to the per-pixel
probability of an instrument. :class:`NetworkSegmenter` runs it with PyTorch or ONNX Runtime on
uint8 frames of any size and gives the boolean tool mask the AR overlay leaves unpainted.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from radioguide.errors import DataError
from radioguide.learn.checkpoint import load_checkpoint, load_model
from radioguide.learn.export import check_backend, export_module, onnx_session

__all__ = ["NetworkSegmenter", "ToolProbability", "export_segmenter"]


class ToolProbability(nn.Module):
    """``(B, 3, H, W)`` images in [0, 1] to ``(B, 1, H, W)`` instrument probability."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model: Any = model.eval()  # a segmenting method (``segment``)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Softmax probability of every class but the background, summed."""
        return torch.softmax(self.model.segment(images), dim=1)[:, 1:].sum(dim=1, keepdim=True)


def export_segmenter(model: nn.Module, path: str | Path, height: int, width: int) -> Path:
    """Write the segmenter as ONNX (input ``images``, output ``tool_probability``)."""
    return export_module(ToolProbability(model.cpu()), torch.rand(1, 3, height, width), path,
                         "tool_probability")


class NetworkSegmenter:
    """A trained segmenter as a tool-mask predictor on frames of any size.

    Args:
        checkpoint: The training checkpoint.
        size: (H, W) the network runs at (default: the training size).
        backend: ``torch`` or ``onnx`` (ONNX Runtime on the CPU).
        threshold: Probability above which a pixel is an instrument.
        device: Torch device for the ``torch`` backend.
    """

    def __init__(self, checkpoint: str | Path, size: tuple[int, int] | None = None,
                 backend: str = "torch", threshold: float = 0.5, device: str = "cpu") -> None:
        check_backend(backend)
        cfg = load_checkpoint(checkpoint).get("train_config", {})
        self.size = size or (int(cfg.get("height", 192)), int(cfg.get("width", 384)))
        model = load_model(checkpoint, device, kind="segmentation")
        self.module = ToolProbability(model).to(device)
        self.backend, self.threshold, self.device = backend, threshold, device
        self._session = None
        self._dir = tempfile.TemporaryDirectory(prefix="radioguide-onnx-")

    def probability(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """(H, W) instrument probability on the image's grid."""
        if image.ndim != 3 or image.shape[2] != 3:
            raise DataError(f"expected an H x W x 3 RGB image, got shape {image.shape}")
        h0, w0 = image.shape[:2]
        h, w = self.size
        x = (cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
             / 255.0).transpose(2, 0, 1)[None]
        if self.backend == "torch":
            with torch.no_grad():
                p = self.module(torch.from_numpy(x).to(self.device)).cpu().numpy()
        else:
            if self._session is None:
                path = export_segmenter(self.module.model, Path(self._dir.name) / "seg.onnx",
                                        h, w)
                self.module.to(self.device)
                self._session = onnx_session(path)
            p = self._session.run(["tool_probability"], {"images": x})[0]
        return cv2.resize(p[0, 0], (w0, h0), interpolation=cv2.INTER_LINEAR)

    def predict_mask(self, image: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """(H, W) True on instruments."""
        return self.probability(image) > self.threshold
