"""The probe's sensing area: axis-surface intersection, footprint, laser ground truth, axis.

Geometry (thesis ch. 3): the axis meets the surface; the collimator's footprint. Learned
detection inputs (thesis ch. 7): the laser spot as ground truth, the probe axis in the image.
"""

from radioguide.sensing.area_metrics import SensingAreaScores, sensing_area_scores
from radioguide.sensing.axis import (
    axis_points,
    dark_probe_mask,
    order_axis_points,
    read_axis_file,
    write_axis_file,
)
from radioguide.sensing.footprint import Footprint, collimator_footprint
from radioguide.sensing.intersect import (
    PoseUncertainty,
    SensingResult,
    intersect_point_cloud,
    intersect_surface,
    march_ray,
    march_rays,
)
from radioguide.sensing.laser import LaserSpot, find_laser_spot

__all__ = [
    "Footprint",
    "LaserSpot",
    "PoseUncertainty",
    "SensingAreaScores",
    "SensingResult",
    "axis_points",
    "collimator_footprint",
    "dark_probe_mask",
    "find_laser_spot",
    "intersect_point_cloud",
    "intersect_surface",
    "march_ray",
    "march_rays",
    "order_axis_points",
    "read_axis_file",
    "sensing_area_scores",
    "write_axis_file",
]
