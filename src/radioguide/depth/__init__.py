"""Self-supervised laparoscopic depth (thesis ch. 4-5): losses, warping, evaluation."""

from radioguide.depth.metrics import DepthMetrics, depth_metrics
from radioguide.depth.photometric import (
    appearance_loss,
    lr_consistency_loss,
    smoothness_loss,
    ssim,
    warp_horizontal,
)

__all__ = [
    "DepthMetrics",
    "appearance_loss",
    "depth_metrics",
    "lr_consistency_loss",
    "smoothness_loss",
    "ssim",
    "warp_horizontal",
]
