"""The gamma map of a session, saved: numbers, a coloured point cloud and a picture.

- ``gamma_map.npz``: ``points_mm`` (rows, cols, 3, the map's reference view: the left camera
  of the first surface), ``pixels`` (rows, cols, 2), ``rate_cps`` (rows, cols,
  contact-equivalent cps, NaN where nothing was read), ``weight``, ``exposure_s`` and
  ``coverage_counts`` (:meth:`GammaMap.coverage`, 1 MBq) per cell, ``background_cps``,
  ``step_px`` and the camera's ``K``; of a mosaic (a map over several sites) these are its
  first patch's, and each patch ``k`` has ``patch{k}_points_mm`` (tissue frame),
  ``patch{k}_rate_cps``, ``patch{k}_coverage_counts`` and ``patch{k}_T_tissue_patch``;
- ``gamma_map.ply``: the read cells of every patch (tissue frame, mm), coloured by rate from
  the background (blue) to the highest rate (red), with ``rate_cps`` and ``coverage_counts``
  as scalar properties;
- ``gamma_map.png``: the rates over the reference view's grid, the same colours, unread black.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.gamma_map import GammaMap
from radioguide.gamma.mosaic import GammaMosaic
from radioguide.geometry.se3 import apply_transform
from radioguide.surface.depth_map import write_ply
from radioguide.utils.atomic import atomic_path, write_bytes_atomic

__all__ = ["MAP_FILES", "highest_rate", "map_colours", "rate_colours", "save_gamma_map"]

MAP_FILES = ("gamma_map.npz", "gamma_map.ply", "gamma_map.png")


def rate_colours(rates: NDArray[np.float64], low: float, high: float) -> NDArray[np.uint8]:
    """(..., 3) RGB of rates on OpenCV's turbo scale from ``low`` (blue) to ``high`` (red)."""
    span = high - low if high > low else 1.0
    level = np.clip((np.nan_to_num(rates, nan=low) - low) / span, 0.0, 1.0)
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_TURBO)
    return lut[(255 * level).astype(np.uint8).ravel(), 0, ::-1].reshape(*rates.shape, 3)


def map_colours(gamma_map: GammaMap, high: float | None = None
                ) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    """The map's rates (rows, cols; NaN unread) and their colours (rows, cols, 3 RGB).

    From the background (blue) to the highest rate (red: ``high`` when given); without a
    background from the lowest.
    """
    rates = gamma_map.values()
    background = gamma_map.background()
    read = np.isfinite(rates)
    low = background if np.isfinite(background) else float(np.nanmin(rates)) if read.any() else 0
    if high is None:
        high = float(np.nanmax(rates)) if read.any() else low + 1.0
    return rates, rate_colours(rates, low, high)


def highest_rate(maps: list[GammaMap]) -> float | None:
    """The highest cell rate over several maps, cps (None: none read): one colour scale."""
    tops = [float(np.nanmax(v)) for v in (m.values() for m in maps) if np.isfinite(v).any()]
    return max(tops) if tops else None


def save_gamma_map(gamma_map: GammaMap | GammaMosaic, folder: str | os.PathLike[str]
                   ) -> list[Path]:
    """Write :data:`MAP_FILES` into ``folder`` (each atomically); the paths written."""
    out = Path(folder)
    patches = ([(gamma_map, np.eye(4))] if isinstance(gamma_map, GammaMap)
               else list(zip(gamma_map.patches, gamma_map.T_tissue_patch, strict=True)))
    first = patches[0][0]
    high = highest_rate([p for p, _ in patches])
    rates, colours = map_colours(first, high)
    background = first.background()
    read = np.isfinite(rates)
    arrays: dict[str, Any] = {
        "points_mm": first.points.reshape(*first.grid_shape, 3),
        "pixels": first.pixels.reshape(*first.grid_shape, 2), "rate_cps": rates,
        "weight": first.weight.reshape(first.grid_shape),
        "exposure_s": first.exposure.reshape(first.grid_shape),
        "coverage_counts": first.coverage(), "background_cps": np.float64(background),
        "step_px": np.int64(first.step), "K": np.asarray(first.camera.K, np.float64)}
    cloud, cloud_colours, cloud_rates, cloud_coverage = [], [], [], []
    for k, (patch, T) in enumerate(patches):
        patch_rates, patch_colours = map_colours(patch, high)
        points = apply_transform(T, patch.points)
        coverage = patch.coverage()
        if len(patches) > 1:
            arrays.update({f"patch{k}_points_mm": points, f"patch{k}_rate_cps": patch_rates,
                           f"patch{k}_coverage_counts": coverage,
                           f"patch{k}_T_tissue_patch": np.asarray(T, np.float64)})
        seen = np.isfinite(patch_rates)
        cloud.append(points[seen])
        cloud_colours.append(patch_colours[seen])
        cloud_rates.append(patch_rates[seen])
        cloud_coverage.append(coverage[seen])
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_bytes_atomic(out / "gamma_map.npz", buffer.getvalue())
    write_ply(out / "gamma_map.ply", np.concatenate(cloud), np.concatenate(cloud_colours),
              {"rate_cps": np.concatenate(cloud_rates),
               "coverage_counts": np.concatenate(cloud_coverage)})
    picture = np.where(read[..., None], colours, 0).astype(np.uint8)
    size = (first.camera.width, first.camera.height)
    picture = cv2.resize(picture, size, interpolation=cv2.INTER_NEAREST)
    with atomic_path(out / "gamma_map.png") as tmp:
        if not cv2.imwrite(str(tmp), picture[..., ::-1]):
            raise OSError(f"cannot write {out / 'gamma_map.png'}")
    return [out / name for name in MAP_FILES]
