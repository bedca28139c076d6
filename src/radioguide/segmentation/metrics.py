"""Tool-segmentation scores: IoU (Jaccard) and Dice per image, then averaged (thesis ch. 6).

An image in which neither the truth nor the prediction has any tool pixel scores 1 on both
(nothing to find, nothing found), the convention of the EndoVis challenges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from radioguide.errors import DataError

__all__ = ["SegmentationScores", "iou_dice", "mean_scores"]


def iou_dice(pred: ArrayLike, truth: ArrayLike) -> tuple[float, float]:
    """IoU and Dice of two binary (H, W) masks (non-zero = tool).

    Raises:
        DataError: If the shapes differ.
    """
    p = np.asarray(pred) > 0
    t = np.asarray(truth) > 0
    if p.shape != t.shape:
        raise DataError(f"prediction {p.shape} and truth {t.shape} masks differ in shape")
    inter = int(np.count_nonzero(p & t))
    union = int(np.count_nonzero(p | t))
    if union == 0:
        return 1.0, 1.0
    return inter / union, 2 * inter / (int(np.count_nonzero(p)) + int(np.count_nonzero(t)))


@dataclass(frozen=True)
class SegmentationScores:
    """Mean and standard deviation of IoU and Dice over images."""

    iou: float
    dice: float
    iou_std: float
    dice_std: float
    n_images: int


def mean_scores(pairs: list[tuple[float, float]]) -> SegmentationScores:
    """Average per-image ``(iou, dice)`` pairs.

    Raises:
        DataError: If there is no image.
    """
    if not pairs:
        raise DataError("no image with a ground-truth mask to score")
    a = np.asarray(pairs, dtype=np.float64)
    return SegmentationScores(float(a[:, 0].mean()), float(a[:, 1].mean()),
                              float(a[:, 0].std()), float(a[:, 1].std()), len(pairs))
