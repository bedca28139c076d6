"""Evaluating tool segmentation (IoU, Dice) and SDSNet's depth (reconstruction SSIM).

Tables in the format of thesis Tables 6.1-6.3: method, IoU and Dice in percent (mean over
images, an image with no tool in truth and prediction counting 1), and the depth branch's SSIM
between the left image and its reconstruction from the right one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from radioguide.errors import DataError
from radioguide.learn.batch import collate_stereo
from radioguide.learn.evaluate import evaluate
from radioguide.learn.method import SelfSupervisedDepth
from radioguide.segmentation.metrics import SegmentationScores, iou_dice, mean_scores

__all__ = ["SegEvalResult", "evaluate_segmentation", "format_segmentation_table"]


@dataclass(frozen=True)
class SegEvalResult:
    """Segmentation scores, and the depth SSIM when the model has a depth branch."""

    scores: SegmentationScores
    depth_ssim: float = float("nan")
    trivial_iou: float = float("nan")


@torch.no_grad()
def evaluate_segmentation(model: nn.Module, dataset: Sequence, batch_size: int = 8,
                          device: torch.device | str = "cpu",
                          progress: Callable[[int, int], None] | None = None) -> SegEvalResult:
    """Score a segmenter on the samples that carry a ground-truth mask.

    ``trivial_iou`` is the IoU of the best constant predictor (all tool or all background) on
    the same images, the floor a learned segmenter must clear.

    Raises:
        DataError: If the model does not segment, or no sample has a mask.
    """
    if not hasattr(model, "segment"):
        raise DataError(f"a {getattr(model, 'name', type(model).__name__)} model does not "
                        f"segment tools")
    net: Any = model.to(device).eval()  # a segmenter: ``segment``
    pairs: list[tuple[float, float]] = []
    trivial: dict[bool, list[float]] = {True: [], False: []}
    n = len(dataset)
    for start in range(0, n, batch_size):
        batch = collate_stereo([dataset[i] for i in range(start, min(n, start + batch_size))])
        pred = net.segment(batch.left.to(device)).argmax(dim=1).cpu().numpy()
        for k in range(pred.shape[0]):
            if not bool(batch.has_mask[k]):
                continue
            truth = batch.mask[k, 0].numpy()
            pairs.append(iou_dice(pred[k], truth))
            for const in (True, False):
                trivial[const].append(iou_dice(np.full(truth.shape, const), truth)[0])
        if progress is not None:
            progress(min(n, start + batch_size), n)
    scores = mean_scores(pairs)
    ssim = float("nan")
    if isinstance(model, SelfSupervisedDepth) and model.config.variant != "seg_only":
        ssim = evaluate(model, dataset, batch_size=batch_size, device=device).ssim_mean
    return SegEvalResult(scores, ssim, max(float(np.mean(v)) for v in trivial.values()))


def format_segmentation_table(rows: Sequence[tuple[str, SegEvalResult]], title: str = "") -> str:
    """Method | IoU (%) | Dice (%) | depth SSIM, one row per result."""
    lines = [title] if title else []
    lines += ["| Method | IoU (%) | Dice (%) | Depth SSIM |", "|---|---|---|---|"]
    for name, r in rows:
        ssim = f"{100 * r.depth_ssim:.1f}" if np.isfinite(r.depth_ssim) else "-"
        lines.append(f"| {name} | {100 * r.scores.iou:.2f} | {100 * r.scores.dice:.2f} | "
                     f"{ssim} |")
    return "\n".join(lines)
