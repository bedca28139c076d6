"""The probe's sensing area: axis-surface intersection and collimator footprint (thesis ch. 3)."""

from radioguide.sensing.footprint import Footprint, collimator_footprint
from radioguide.sensing.intersect import (
    PoseUncertainty,
    SensingResult,
    intersect_point_cloud,
    intersect_surface,
    march_ray,
    march_rays,
)

__all__ = [
    "Footprint",
    "PoseUncertainty",
    "SensingResult",
    "collimator_footprint",
    "intersect_point_cloud",
    "intersect_surface",
    "march_ray",
    "march_rays",
]
