"""Depth evaluation by the field's protocol (D. Eigen et al., NeurIPS 2014; thesis Tables 4-5).

Abs Rel, Sq Rel, RMSE, RMSE log and the accuracies delta < 1.25, 1.25^2, 1.25^3 over the
pixels with a valid ground truth below a cap (e.g. 150 mm), either metric (the stereo
baseline fixes the scale) or with per-frame median scaling (monocular protocol).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from radioguide.errors import DataError

__all__ = ["DepthMetrics", "depth_metrics"]


@dataclass(frozen=True)
class DepthMetrics:
    """The seven metrics and the pixels they rest on."""

    abs_rel: float
    sq_rel: float
    rmse: float
    rmse_log: float
    a1: float
    a2: float
    a3: float
    n_pixels: int
    scale: float

    def to_dict(self) -> dict[str, float]:
        """Plain values."""
        return asdict(self)


def depth_metrics(pred: ArrayLike, truth: ArrayLike, max_depth_mm: float = 150.0,
                  min_depth_mm: float = 1e-3, median_scaling: bool = False,
                  mask: ArrayLike | None = None) -> DepthMetrics:
    """Compare a predicted depth map with the ground truth (same grid, mm).

    Args:
        pred: (H, W) predicted depth.
        truth: (H, W) true depth, 0 or NaN where unknown.
        max_depth_mm: Ground truth beyond this is left out; predictions are clipped to it.
        min_depth_mm: Smallest depth (predictions are clipped up to it).
        median_scaling: Scale the prediction by median(truth) / median(pred) first.
        mask: Optional (H, W) extra validity mask.

    Returns:
        The metrics.

    Raises:
        DataError: If the shapes differ or no pixel is valid.
    """
    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(truth, dtype=np.float64)
    if p.shape != t.shape:
        raise DataError(f"prediction {p.shape} and ground truth {t.shape} differ in shape")
    valid = np.isfinite(t) & (t > min_depth_mm) & (t < max_depth_mm) & np.isfinite(p)
    if mask is not None:
        valid &= np.asarray(mask, dtype=bool)
    if not valid.any():
        raise DataError("no valid ground-truth pixel to evaluate")
    p, t = p[valid], t[valid]
    scale = float(np.median(t) / np.median(p)) if median_scaling else 1.0
    p = np.clip(p * scale, min_depth_mm, max_depth_mm)
    ratio = np.maximum(p / t, t / p)
    return DepthMetrics(
        abs_rel=float(np.mean(np.abs(p - t) / t)),
        sq_rel=float(np.mean((p - t) ** 2 / t)),
        rmse=float(np.sqrt(np.mean((p - t) ** 2))),
        rmse_log=float(np.sqrt(np.mean((np.log(p) - np.log(t)) ** 2))),
        a1=float(np.mean(ratio < 1.25)), a2=float(np.mean(ratio < 1.25 ** 2)),
        a3=float(np.mean(ratio < 1.25 ** 3)), n_pixels=int(valid.sum()), scale=scale)
