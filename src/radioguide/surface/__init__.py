"""Tissue surface from stereo, structured light, SfM or a depth network (thesis ch. 3, 5)."""

from radioguide.surface.depth_map import (
    DepthAccuracy,
    SurfaceEstimate,
    depth_accuracy,
    load_surface,
)
from radioguide.surface.stereo import StereoConfig, StereoDepth

__all__ = [
    "DepthAccuracy",
    "StereoConfig",
    "StereoDepth",
    "SurfaceEstimate",
    "depth_accuracy",
    "load_surface",
]
