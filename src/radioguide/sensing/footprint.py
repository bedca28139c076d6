"""The tissue region a collimated gamma probe counts from, at the current distance.

A collimator's angular response falls to half its on-axis value at half the FWHM angle from
the axis (SENSEI: ~40 degrees FWHM). The footprint is where that cone from the tip meets the
tissue: rays on the cone are marched over the depth map, the hits projected into the image
and an ellipse fitted there (``cv2.fitEllipse``) for drawing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from radioguide.sensing.intersect import march_rays
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["Footprint", "collimator_footprint"]


@dataclass
class Footprint:
    """The counting region on the tissue.

    Attributes:
        points_mm: (K, 3) where the cone's rays meet the tissue (left camera frame).
        pixels: (K, 2) their left-image pixels.
        ellipse: OpenCV rotated rect ``((cx, cy), (width, height), angle_deg)`` fitted to the
            pixels.
        area_mm2: Area of the polygon on the tissue.
        fwhm_deg: The collimator's FWHM.
    """

    points_mm: NDArray[np.float64]
    pixels: NDArray[np.float64]
    ellipse: tuple[tuple[float, float], tuple[float, float], float]
    area_mm2: float
    fwhm_deg: float


def _polygon_area(points: NDArray[np.float64]) -> float:
    """Area of a closed 3D polygon (vertices in order), by the cross-product sum."""
    c = points - points.mean(0)
    return 0.5 * float(np.linalg.norm(np.cross(c, np.roll(c, -1, axis=0)).sum(0)))


def collimator_footprint(surface: SurfaceEstimate, tip_mm: ArrayLike, axis_dir: ArrayLike,
                         fwhm_deg: float = 40.0, n_rays: int = 36,
                         max_distance_mm: float = 200.0, step_mm: float = 1.0
                         ) -> Footprint | None:
    """Intersect the collimator's half-response cone with the tissue.

    Args:
        surface: Depth map in the left camera.
        tip_mm: (3,) probe tip, left camera frame.
        axis_dir: (3,) probe axis (towards the tissue).
        fwhm_deg: Full width at half maximum of the angular response, degrees.
        n_rays: Rays on the cone.
        max_distance_mm: Farthest distance searched along each ray.
        step_mm: Sampling step along the rays (each crossing is then narrowed by bisection;
            a drawn outline needs no finer search than the central ray's).

    Returns:
        The footprint, or None when fewer than 5 rays meet the tissue.
    """
    tip = np.asarray(tip_mm, dtype=np.float64).reshape(3)
    a = np.asarray(axis_dir, dtype=np.float64).reshape(3)
    if not (np.all(np.isfinite(tip)) and np.all(np.isfinite(a))) or not 0 < fwhm_deg < 180:
        return None
    a = a / np.linalg.norm(a)
    e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    half = math.radians(fwhm_deg / 2.0)
    phi = np.linspace(0.0, 2.0 * np.pi, n_rays, endpoint=False)
    dirs = (math.cos(half) * a + math.sin(half) * (np.cos(phi)[:, None] * e1
                                                   + np.sin(phi)[:, None] * e2))
    t = march_rays(surface, tip, dirs, max_distance_mm, step_mm)
    hit = np.isfinite(t)
    if hit.sum() < 5:
        return None
    pts = tip + t[hit, None] * dirs[hit]
    px = surface.camera.project(pts)
    ellipse = cv2.fitEllipse(px.astype(np.float32))
    (cx, cy), (w, h), ang = ellipse
    return Footprint(pts, px, ((float(cx), float(cy)), (float(w), float(h)), float(ang)),
                     _polygon_area(pts), fwhm_deg)
