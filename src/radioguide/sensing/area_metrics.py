"""Scores of a sensing-point detector in the thesis's format (Tables 7.1-7.3).

2D: Euclidean pixel error, mean / standard deviation / median; R^2 over the x and y coordinates
with the true values first (``1 - SS_res / SS_tot`` of each coordinate about the true mean,
averaged; the published code had the arguments swapped). 3D: prediction and truth
back-projected with the frame's depth map and the intrinsics; where the depth at a pixel is
missing, the median of the valid depth in the 5 x 5 window around it; a frame whose pixel has
no depth even there cannot be scored in 3D and is counted, as is a frame without a prediction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radioguide.errors import DataError

__all__ = ["SensingAreaScores", "depth_at", "r2_score", "sensing_area_scores"]


@dataclass(frozen=True)
class SensingAreaScores:
    """The table's numbers and how many frames they rest on."""

    mean_px: float
    std_px: float
    median_px: float
    r2: float
    mean_mm: float
    std_mm: float
    median_mm: float
    n_frames: int
    n_scored_2d: int
    n_scored_3d: int


def r2_score(y_true: ArrayLike, y_pred: ArrayLike) -> float:
    """Coefficient of determination of (N, D) predictions, true values first, averaged over D."""
    t = np.asarray(y_true, dtype=np.float64)
    t = t.reshape(len(t), -1)
    p = np.asarray(y_pred, dtype=np.float64).reshape(t.shape)
    ss_res = ((t - p) ** 2).sum(axis=0)
    ss_tot = ((t - t.mean(axis=0)) ** 2).sum(axis=0)
    if np.any(ss_tot == 0):
        raise DataError("R^2 is undefined: the true values do not vary")
    return float(np.mean(1.0 - ss_res / ss_tot))


def depth_at(depth: NDArray[np.floating], px: ArrayLike, window: int = 5) -> float:
    """Depth at a pixel (nearest), or the median of the valid depth in a window around it.

    Returns:
        The depth, NaN when there is none in the window or the pixel is outside.
    """
    x, y = (int(round(float(v))) for v in np.asarray(px, dtype=np.float64))
    h, w = depth.shape
    if not (0 <= x < w and 0 <= y < h):
        return float("nan")
    d = float(depth[y, x])
    if np.isfinite(d) and d > 0:
        return d
    r = window // 2
    patch = np.asarray(depth[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1], np.float64)
    ok = np.isfinite(patch) & (patch > 0)
    return float(np.median(patch[ok])) if ok.any() else float("nan")


def _backproject(K: NDArray[np.float64], px: NDArray[np.float64], z: float) -> NDArray:
    return np.array([(px[0] - K[0, 2]) / K[0, 0] * z, (px[1] - K[1, 2]) / K[1, 1] * z, z])


def sensing_area_scores(pred_px: ArrayLike, true_px: ArrayLike,
                        depths: Sequence[NDArray[np.floating] | None] | None = None,
                        K: ArrayLike | None = None) -> SensingAreaScores:
    """Score predictions against the laser ground truth.

    Args:
        pred_px: (N, 2) predicted (x, y), NaN where a detector found nothing.
        true_px: (N, 2) true (x, y).
        depths: Optional per-frame (H, W) depth maps (mm; None for frames without), for 3D.
        K: (3, 3) intrinsics of the depth maps' camera (needed with ``depths``).

    Returns:
        The scores; all NaN (with ``n_scored_2d == 0``) when no frame has a prediction, e.g.
        a segmenter that found nothing anywhere: a 100 % failure rate is a result.

    Raises:
        DataError: On shape mismatches.
    """
    p = np.asarray(pred_px, dtype=np.float64)
    t = np.asarray(true_px, dtype=np.float64)
    if p.shape != t.shape or p.ndim != 2 or p.shape[1] != 2:
        raise DataError(f"predictions {p.shape} and truth {t.shape} must both be N x 2")
    ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(t), axis=1)
    if not ok.any():
        nan = float("nan")
        return SensingAreaScores(nan, nan, nan, nan, nan, nan, nan, len(p), 0, 0)
    err = np.linalg.norm(p[ok] - t[ok], axis=1)
    try:
        r2 = r2_score(t[ok], p[ok]) if ok.sum() >= 2 else float("nan")
    except DataError:  # the true points do not vary: R^2 is undefined, the rest is not
        r2 = float("nan")
    err3d: list[float] = []
    if depths is not None:
        if K is None or len(depths) != len(p):
            raise DataError("3D scores need the intrinsics and one depth map (or None) per frame")
        Km = np.asarray(K, dtype=np.float64)
        for k in np.flatnonzero(ok):
            d = depths[int(k)]
            if d is None:
                continue
            zp, zt = depth_at(d, p[k]), depth_at(d, t[k])
            if np.isfinite(zp) and np.isfinite(zt):
                err3d.append(float(np.linalg.norm(_backproject(Km, p[k], zp)
                                                  - _backproject(Km, t[k], zt))))
    e3 = np.asarray(err3d) if err3d else np.full(1, np.nan)
    return SensingAreaScores(float(err.mean()), float(err.std()), float(np.median(err)), r2,
                             float(np.mean(e3)), float(np.std(e3)), float(np.median(e3)),
                             len(p), int(ok.sum()), len(err3d))
