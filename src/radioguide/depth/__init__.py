"""Self-supervised laparoscopic depth (thesis ch. 4-5): losses, warping, evaluation."""

from radioguide.depth.convert import depth_to_disparity, disparity_to_depth, sigmoid_to_depth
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
    "depth_to_disparity",
    "disparity_to_depth",
    "lr_consistency_loss",
    "sigmoid_to_depth",
    "smoothness_loss",
    "ssim",
    "warp_horizontal",
]
