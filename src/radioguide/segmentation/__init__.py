"""Surgical tool segmentation: SDSNet (thesis ch. 6), its U-Net teacher and baseline, EndoVis.

SDSNet shares the depth package's encoder, decoder, losses and training loop
(:func:`radioguide.learn.train` with ``method: sdsnet`` or ``unet``); see ``docs/segmentation.md``.
"""

from radioguide.segmentation.endovis import EndoVisTools, read_binary_mask
from radioguide.segmentation.evaluate import (
    SegEvalResult,
    evaluate_segmentation,
    format_segmentation_table,
)
from radioguide.segmentation.metrics import SegmentationScores, iou_dice, mean_scores
from radioguide.segmentation.sdsnet import VARIANTS, SDSNet, SDSNetConfig, SegmentationBranch
from radioguide.segmentation.teacher import SemiGroundTruth
from radioguide.segmentation.unet import UNet, UNetConfig, mask_loss

__all__ = [
    "VARIANTS",
    "EndoVisTools",
    "SDSNet",
    "SDSNetConfig",
    "SegEvalResult",
    "SegmentationBranch",
    "SegmentationScores",
    "SemiGroundTruth",
    "UNet",
    "UNetConfig",
    "evaluate_segmentation",
    "format_segmentation_table",
    "iou_dice",
    "mask_loss",
    "mean_scores",
    "read_binary_mask",
]
