"""A trained sensing-point detector on new laser-off frames (``radioguide sensing predict``).

The regression network (:class:`~radioguide.sensing.learned.SensingAreaNet`) needs the probe's
axis points: read from an axis file, or found in the frame. With the camera's calibration the
axis is the probe's silhouette axis (:func:`~radioguide.sensing.silhouette.silhouette_axis`:
its two straight edges and known diameter, a trained probe segmenter's mask as the guide if
given); without it, a probe mask (the segmenter's, or the classical dark-probe mask) and its
principal axis. The U-Net spot baseline needs only the image. Frames where the axis cannot be
found give no point.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.learn.checkpoint import load_checkpoint, load_model
from radioguide.sensing.axis import axis_points, dark_probe_mask
from radioguide.sensing.jerry_folder import fit_image, normalised_to_pixels, pixels_to_normalised
from radioguide.sensing.silhouette import silhouette_axis
from radioguide.sensing.spot import spot_pixel

__all__ = ["SensingPrediction", "SensingPredictor"]


@dataclass(frozen=True)
class SensingPrediction:
    """One frame's sensing point.

    Attributes:
        found: Whether a point was predicted.
        point_px: (2,) (x, y) in the frame's pixels, NaN when not found.
        axis_px: (n, 2) the axis points used (back to tip), None for the spot baseline.
        axis_source: ``file``, ``silhouette``, ``segmenter`` (its mask's axis, or with a
            calibration its mask guiding the silhouette axis), ``dark_probe`` or ``none``.
        reason: Why there is no point ("" when found).
    """

    found: bool
    point_px: NDArray[np.float64]
    axis_px: NDArray[np.float64] | None
    axis_source: str
    reason: str = ""


class SensingPredictor:
    """A sensing-area checkpoint (``sensing`` regression or ``unet`` spot baseline).

    Args:
        checkpoint: The training checkpoint.
        probe_segmenter: Optional segmentation checkpoint trained on probe masks, used for
            the axis when no axis points are given (else the classical dark-probe mask).
        device: Torch device.
        camera: The frames' calibration: the axis is then found from the probe's silhouette
            (the segmenter's mask, if given, as its guide).
    """

    def __init__(self, checkpoint: str | Path, probe_segmenter: str | Path | None = None,
                 device: str = "cpu", camera: PinholeCamera | None = None) -> None:
        cfg = load_checkpoint(checkpoint).get("train_config", {})
        self.model = load_model(checkpoint, device, kind="sensing")
        self.size = (int(cfg.get("height", 224)), int(cfg.get("width", 224)))
        self.fit = str(cfg.get("data", {}).get("fit", "resize"))
        self.stereo = bool(getattr(self.model.config, "stereo", False))
        self.n_points = int(getattr(self.model.config, "n_points", 50))
        self.device = device
        self.camera = camera
        self._segmenter = None
        if probe_segmenter is not None:
            from radioguide.segmentation.inference import NetworkSegmenter

            self._segmenter = NetworkSegmenter(probe_segmenter, device=device)

    @property
    def needs_axis(self) -> bool:
        """Whether the model takes the probe's axis points."""
        return self.model.name == "sensing"

    def find_axis(self, rgb: NDArray[np.uint8]) -> tuple[NDArray[np.float64], str]:
        """The probe's axis points in a frame (NaN if not found), and what found them."""
        mask = self._segmenter.predict_mask(rgb) if self._segmenter is not None else None
        if self.camera is not None:
            found = silhouette_axis(rgb, self.camera, self.n_points, mask=mask)
            return found.points_px, "segmenter" if mask is not None else "silhouette"
        if mask is not None:
            return axis_points(mask, self.n_points), "segmenter"
        return axis_points(dark_probe_mask(rgb), self.n_points), "dark_probe"

    @torch.no_grad()
    def predict(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None = None,
                axis_px: NDArray[np.floating] | None = None) -> SensingPrediction:
        """The sensing point of one frame.

        Args:
            left: (H, W, 3) RGB laser-off image of the camera the model was trained on.
            right: The other camera's image (stereo models).
            axis_px: Optional (n, 2) axis points (x, y), back to tip; found in ``left`` if None.
        """
        if left.ndim != 3 or left.shape[2] != 3:
            raise DataError(f"expected an H x W x 3 RGB image, got shape {left.shape}")
        image, scale, offset = fit_image(left, self.size, self.fit)
        if not self.needs_axis:
            prob = torch.softmax(self.model.segment(torch.from_numpy(image)[None].to(
                self.device)), dim=1)[0, 1].cpu().numpy()
            px = spot_pixel(prob, scale, offset)
            if not np.all(np.isfinite(px)):
                return SensingPrediction(False, px, None, "none", "no spot segmented")
            return SensingPrediction(True, px, None, "none")
        if self.stereo:
            if right is None:
                raise DataError("this model is stereo: give the right image too")
            image = np.concatenate([image, fit_image(right, self.size, self.fit)[0]])
        source = "file"
        if axis_px is None:
            axis_px, source = self.find_axis(left)
        axis = np.asarray(axis_px, np.float64)
        if axis.shape != (self.n_points, 2):
            raise DataError(f"expected {self.n_points} axis points, got shape {axis.shape}")
        if not np.all(np.isfinite(axis)):
            return SensingPrediction(False, np.full(2, np.nan), None, source,
                                     "probe not found in the image")
        points = pixels_to_normalised(axis, scale, offset, self.size)
        norm = self.model(torch.from_numpy(image)[None].to(self.device),
                          torch.tensor(points, dtype=torch.float32)[None].to(self.device))
        px = normalised_to_pixels(norm[0].double().cpu().numpy(), scale, offset, self.size)
        return SensingPrediction(True, px, axis, source)
