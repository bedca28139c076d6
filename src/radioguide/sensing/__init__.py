"""The probe's sensing area: axis-surface intersection, footprint, laser ground truth, axis.

Geometry (thesis ch. 3): the axis meets the surface; the collimator's footprint. Learned
detection inputs (thesis ch. 7): the laser spot as ground truth, the probe axis in the image
(from a probe mask, or from the plain probe's silhouette and known diameter).
"""

from radioguide.sensing.area_metrics import SensingAreaScores, sensing_area_scores
from radioguide.sensing.axis import (
    axis_points,
    dark_probe_mask,
    dark_probe_masks,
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
from radioguide.sensing.probe_region import grey_probe_mask, probe_regions
from radioguide.sensing.silhouette import SilhouetteAxis, SilhouetteConfig, silhouette_axis

__all__ = [
    "Footprint",
    "LaserSpot",
    "PoseUncertainty",
    "SensingAreaScores",
    "SensingResult",
    "SilhouetteAxis",
    "SilhouetteConfig",
    "axis_points",
    "collimator_footprint",
    "dark_probe_mask",
    "dark_probe_masks",
    "find_laser_spot",
    "grey_probe_mask",
    "intersect_point_cloud",
    "intersect_surface",
    "march_ray",
    "march_rays",
    "order_axis_points",
    "probe_regions",
    "read_axis_file",
    "sensing_area_scores",
    "silhouette_axis",
    "write_axis_file",
]
