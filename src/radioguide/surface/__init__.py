"""Tissue surface from stereo, structured light, SfM or a depth network (thesis ch. 3, 5)."""

from radioguide.surface.depth_map import (
    DepthAccuracy,
    SurfaceEstimate,
    depth_accuracy,
    load_surface,
    write_ply,
)
from radioguide.surface.learned import DepthPredictor, learned_surface, median_scale
from radioguide.surface.sfm import SfmConfig, SfmResult, reconstruct_sweep
from radioguide.surface.stereo import RectifiedGrid, StereoConfig, StereoDepth
from radioguide.surface.structured_light import (
    ProjectorCodes,
    StructuredLightConfig,
    decode_gray_code,
    decode_phase,
    decode_projector,
    depth_from_projector,
    depth_from_stereo_codes,
)

__all__ = [
    "DepthAccuracy",
    "DepthPredictor",
    "ProjectorCodes",
    "RectifiedGrid",
    "SfmConfig",
    "SfmResult",
    "StereoConfig",
    "StereoDepth",
    "StructuredLightConfig",
    "SurfaceEstimate",
    "decode_gray_code",
    "decode_phase",
    "decode_projector",
    "depth_accuracy",
    "depth_from_projector",
    "depth_from_stereo_codes",
    "learned_surface",
    "load_surface",
    "median_scale",
    "reconstruct_sweep",
    "write_ply",
]
