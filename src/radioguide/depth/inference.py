"""Deploying a trained depth method: ONNX export, and one predictor for PyTorch or ONNX Runtime.

:class:`DepthInference` is the deployable graph: RGB in [0, 1] (the left image, or both views
stacked for SADepth) to the left depth in mm, the rig's focal length and baseline baked in.
:func:`export_onnx` writes it with ``torch.onnx.export``; :class:`NetworkDepth` runs either
backend on uint8 images of any size (resized to the network's size and back) and satisfies the
AR pipeline's :class:`~radioguide.surface.learned.DepthPredictor` protocol.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from radioguide.errors import ConfigError, DataError
from radioguide.learn.checkpoint import load_checkpoint, load_model
from radioguide.learn.export import check_backend, export_module, onnx_session
from radioguide.learn.method import SelfSupervisedDepth

__all__ = ["DepthInference", "NetworkDepth", "export_onnx"]

class DepthInference(nn.Module):
    """``(B, C, H, W)`` images in [0, 1] to ``(B, 1, H, W)`` left depth (mm).

    Args:
        method: The trained method.
        focal_px: Focal length of the rectified left camera at the network's size, px.
        baseline_mm: Stereo baseline, mm.
    """

    focal_px: torch.Tensor  # buffers
    baseline_mm: torch.Tensor

    def __init__(self, method: SelfSupervisedDepth, focal_px: float, baseline_mm: float) -> None:
        super().__init__()
        self.method = method.eval()
        self.register_buffer("focal_px", torch.tensor([float(focal_px)]))
        self.register_buffer("baseline_mm", torch.tensor([float(baseline_mm)]))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Left depth in mm."""
        s = self.method(images)[0][:, :1]
        return self.method.depth_from_sigmoid(s, self.focal_px, self.baseline_mm)


def export_onnx(method: SelfSupervisedDepth, path: str | Path, height: int, width: int,
                focal_px: float, baseline_mm: float) -> Path:
    """Write the deployable depth graph as ONNX (input ``images``, output ``depth_mm``).

    Returns:
        The file written.
    """
    module = DepthInference(method.cpu(), focal_px, baseline_mm)
    return export_module(module, torch.rand(1, method.in_channels, height, width), path,
                         "depth_mm")


class NetworkDepth:
    """A trained depth method as a predictor of left depth (mm) on any image size.

    Args:
        checkpoint: The training checkpoint (``.pt``).
        focal_px: Rectified focal length at the *input image* size, px.
        baseline_mm: Stereo baseline, mm.
        size: (H, W) the network runs at (multiples of 32; default: the training size).
        backend: ``torch`` or ``onnx`` (ONNX Runtime on the CPU; the model is exported next to
            the checkpoint on first use).
        device: Torch device for the ``torch`` backend.
    """

    def __init__(self, checkpoint: str | Path, focal_px: float, baseline_mm: float,
                 size: tuple[int, int] | None = None, backend: str = "torch",
                 device: str = "cpu") -> None:
        check_backend(backend)
        ckpt = load_checkpoint(checkpoint)
        cfg = ckpt.get("train_config", {})
        self.size = size or (int(cfg.get("height", 256)), int(cfg.get("width", 320)))
        if self.size[0] % 32 or self.size[1] % 32:
            raise ConfigError(f"network size {self.size[1]} x {self.size[0]} must be multiples "
                              f"of 32")
        self.method = load_model(checkpoint, device, kind="depth")
        self.focal_px, self.baseline_mm = float(focal_px), float(baseline_mm)
        self.backend = backend
        self.device = device
        self._session = None
        self._session_focal = float("nan")
        self._onnx_dir = tempfile.TemporaryDirectory(prefix="radioguide-onnx-")

    @property
    def stereo(self) -> bool:
        """Whether the network takes both views."""
        return bool(self.method.in_channels == 6)

    def _tensor(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        h, w = self.size
        r = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
        return (r.astype(np.float32) / 255.0).transpose(2, 0, 1)

    def run(self, images: NDArray[np.float32], focal_net: float) -> NDArray[np.float32]:
        """Depth (mm) of a (B, C, H, W) float batch at the network's size."""
        if self.backend == "torch":
            module = DepthInference(self.method, focal_net, self.baseline_mm).to(self.device)
            with torch.no_grad():
                out = module(torch.from_numpy(images).to(self.device))
            return out.cpu().numpy()
        if self._session is None or focal_net != self._session_focal:
            path = export_onnx(self.method, Path(self._onnx_dir.name) / "depth.onnx",
                               *self.size, focal_net, self.baseline_mm)
            self._session = onnx_session(path)
            self._session_focal = focal_net
        return self._session.run(["depth_mm"], {"images": images})[0]

    def predict(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None = None
                ) -> NDArray[np.float32]:
        """(H, W) left depth in mm on the input image's grid.

        Raises:
            DataError: On non-RGB input, or a stereo network without the right image.
        """
        if left.ndim != 3 or left.shape[2] != 3:
            raise DataError(f"expected an H x W x 3 RGB image, got shape {left.shape}")
        h0, w0 = left.shape[:2]
        x = self._tensor(left)
        if self.stereo:
            if right is None or right.shape != left.shape:
                raise DataError("this depth network is stereo: give the right image too, of "
                                "the left image's size")
            x = np.concatenate([x, self._tensor(right)])
        focal_net = self.focal_px * self.size[1] / w0
        depth = self.run(x[None], focal_net)[0, 0]
        return cv2.resize(depth, (w0, h0), interpolation=cv2.INTER_LINEAR)
