"""The settings and the result of the plain probe's silhouette axis.

See :func:`radioguide.sensing.silhouette.silhouette_axis` for the method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["SilhouetteAxis", "SilhouetteConfig"]


@dataclass(frozen=True)
class SilhouetteConfig:
    """Settings of :func:`silhouette_axis`.

    Attributes:
        radius_mm: The probe's radius (SENSEI: 6 mm).
        length_mm: The probe body's length (SENSEI: about 35 mm).
        distance_mm: Plausible distances of the axis from the camera centre, mm.
        max_redness: Largest ``(R - G) / V`` of a probe pixel.
        max_saturation: Largest HSV saturation (0-1) of a probe pixel.
        max_value: Largest HSV value of a probe pixel (a saturated highlight is not kept).
        min_step: Smallest step of ``R - G`` per pixel across an edge (8-bit levels).
        line_tolerance_px: RANSAC inlier distance.
        min_edge_points: Fewest points on an edge line.
        min_fill: Smallest share of the band between the edges inside the region.
        seed: Seeds RANSAC (so a frame's result does not change between runs).
        dehaze: Where no pair of edges passes, try again with smoke taken off the image
            (:func:`radioguide.utils.dehaze.dehaze`): smoke lifts the probe's blacks and
            takes the colour out of the tissue.
    """

    radius_mm: float = 6.0
    length_mm: float = 35.0
    distance_mm: tuple[float, float] = (10.0, 400.0)
    max_redness: float = 0.2
    max_saturation: float = 0.35
    max_value: float = 230.0
    min_step: float = 4.0
    line_tolerance_px: float = 0.7
    min_edge_points: int = 8
    min_fill: float = 0.9
    seed: int = 0
    dehaze: bool = True


@dataclass(frozen=True)
class SilhouetteAxis:
    """The probe's axis found from its silhouette.

    Attributes:
        found: Whether an axis was found.
        points_px: (n, 2) points on the projected axis, (x, y) pixels, back of the probe (the
            end nearer the image border) to the tip; NaN when not found.
        point_cam: (3,) the point of the 3D axis nearest the camera centre, camera frame, mm.
        direction_cam: (3,) unit direction of the 3D axis, camera frame, towards the tip end.
        distance_mm: Distance of the axis from the camera centre, mm.
        edge_points: (2,) arrays (k, 2) of the edge points each side, pixels.
        fill: Share of the band between the edges inside the probe's region.
        quality: In [0, 1]: the share of the visible axis's length that the shorter edge was
            seen along, times the fill, times the share of the region inside the cylinder.
        whole: Whether the whole probe is in view: its region is not cut by the image border
            and is as long as the probe (between 0.75 and 1 + 4 radius / length of it).
        rivals: Other probe-like cylinders found elsewhere in the image (another black
            instrument); where there are any, the quality is halved.
        dehazed: Whether it was found only on the image with smoke taken off.
        reason: Why nothing was found ("" when found).
        rim_fill: The smaller share, of the two sides, of the cylinder's rims (0.9 radius off
            the axis, all along it) that lie on the probe's region or on grey or dark pixels
            beside it, not on tissue.
        core_beside: The share of the dark core's pixels along the cylinder (less a radius at
            each end) that lie outside it.
    """

    found: bool
    points_px: NDArray[np.float64]
    point_cam: NDArray[np.float64] = field(default_factory=lambda: np.full(3, np.nan))
    direction_cam: NDArray[np.float64] = field(default_factory=lambda: np.full(3, np.nan))
    distance_mm: float = math.nan
    edge_points: tuple[NDArray[np.float64], ...] = ()
    fill: float = math.nan
    quality: float = 0.0
    whole: bool = False
    rivals: int = 0
    dehazed: bool = False
    reason: str = ""
    rim_fill: float = math.nan
    core_beside: float = math.nan
