"""Laser ground truth of the sensing point (thesis ch. 7): the spot in light-off images.

With the laparoscope light off, a frame with the probe's laser on minus the same frame with it
off leaves only the laser: fixed glints, the probe and the tissue cancel. The spot is the
brightest connected blob of the difference above a noise-aware threshold; its sub-pixel
position is the intensity-weighted centroid of its core (pixels above half the blob's peak, so a
scattered halo does not pull it). A saturated core is flat and symmetric and stays unbiased. No
blob clearly above the noise (``min_snr`` times the robust noise sigma) means no spot (NaN).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError

__all__ = ["LaserSpot", "find_laser_spot"]


@dataclass(frozen=True)
class LaserSpot:
    """The laser spot in one image.

    Attributes:
        found: Whether a spot was found.
        centre_px: (2,) sub-pixel (x, y) centre, NaN when not found.
        area_px: Pixels of the spot's core.
        peak: Peak of the difference image (0-255 scale).
        snr: Peak over the robust noise sigma of the difference.
        reason: Why no spot was found ("" when found).
    """

    found: bool
    centre_px: NDArray[np.float64]
    area_px: int
    peak: float
    snr: float
    reason: str = ""


def _as_float(image: NDArray, name: str) -> NDArray[np.float32]:
    a = np.asarray(image)
    if a.ndim == 3:
        # the laser is red: the red channel carries it; fall back to the mean for grey input
        a = a[..., 0] if a.shape[2] >= 3 else a.mean(axis=2)
    if a.ndim != 2:
        raise DataError(f"{name} must be an H x W or H x W x 3 image, got shape {a.shape}")
    return a.astype(np.float32)


def find_laser_spot(laser_on: NDArray, laser_off: NDArray, min_snr: float = 8.0,
                    min_area_px: int = 2, core_fraction: float = 0.5) -> LaserSpot:
    """Find the laser spot from a laser-on / laser-off pair (both with the light off).

    Args:
        laser_on: (H, W, 3) RGB (or (H, W)) image with the laser on.
        laser_off: The same view with the laser off.
        min_snr: A spot's peak must exceed this many robust noise sigmas.
        min_area_px: Smallest core, px (single hot pixels are noise).
        core_fraction: The centroid uses the blob's pixels above this fraction of its peak.

    Returns:
        The spot (``found`` False and NaN centre when there is none).

    Raises:
        DataError: If the two images differ in size or are not images.
    """
    on, off = _as_float(laser_on, "laser_on"), _as_float(laser_off, "laser_off")
    if on.shape != off.shape:
        raise DataError(f"laser-on {on.shape} and laser-off {off.shape} images differ in size")
    diff = np.clip(on - off, 0.0, None)
    nan = np.full(2, np.nan)
    noise = 1.4826 * float(np.median(np.abs(on - off - np.median(on - off)))) + 1e-3
    peak = float(diff.max())
    snr = peak / noise
    if snr < min_snr:
        return LaserSpot(False, nan, 0, peak, snr, "no spot above the noise")
    mask = (diff > max(min_snr * noise, 0.2 * peak)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return LaserSpot(False, nan, 0, peak, snr, "no spot above the noise")
    energy = np.bincount(labels.ravel(), weights=diff.ravel(), minlength=n)
    energy[0] = 0.0
    best = int(np.argmax(energy))
    blob = labels == best
    blob_peak = float(diff[blob].max())
    core = blob & (diff >= core_fraction * blob_peak)
    area = int(core.sum())
    if area < min_area_px:
        return LaserSpot(False, nan, area, peak, snr, "the brightest blob is a single pixel")
    ys, xs = np.nonzero(core)
    w = diff[ys, xs] - core_fraction * blob_peak + 1e-6
    centre = np.array([np.sum(w * xs) / np.sum(w), np.sum(w * ys) / np.sum(w)])
    return LaserSpot(True, centre, area, peak, snr)
