"""The gamma map of a session, saved: numbers, a coloured point cloud and a picture.

- ``gamma_map.npz``: ``points_mm`` (rows, cols, 3, the map's reference view: the left camera
  of the first surface), ``pixels`` (rows, cols, 2), ``rate_cps`` (rows, cols,
  contact-equivalent cps, NaN where nothing was read), ``weight`` and ``exposure_s`` per cell,
  ``background_cps``, ``step_px`` and the camera's ``K``;
- ``gamma_map.ply``: the read cells, coloured by rate from the background (blue) to the
  highest rate (red), mm;
- ``gamma_map.png``: the rates over the reference view's grid, the same colours, unread black.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.gamma_map import GammaMap
from radioguide.surface.depth_map import write_ply
from radioguide.utils.atomic import atomic_path, write_bytes_atomic

__all__ = ["MAP_FILES", "map_colours", "rate_colours", "save_gamma_map"]

MAP_FILES = ("gamma_map.npz", "gamma_map.ply", "gamma_map.png")


def rate_colours(rates: NDArray[np.float64], low: float, high: float) -> NDArray[np.uint8]:
    """(..., 3) RGB of rates on OpenCV's turbo scale from ``low`` (blue) to ``high`` (red)."""
    span = high - low if high > low else 1.0
    level = np.clip((np.nan_to_num(rates, nan=low) - low) / span, 0.0, 1.0)
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_TURBO)
    return lut[(255 * level).astype(np.uint8).ravel(), 0, ::-1].reshape(*rates.shape, 3)


def map_colours(gamma_map: GammaMap) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    """The map's rates (rows, cols; NaN unread) and their colours (rows, cols, 3 RGB).

    From the background (blue) to the highest rate (red); without a background from the lowest.
    """
    rates = gamma_map.values()
    background = gamma_map.background()
    read = np.isfinite(rates)
    low = background if np.isfinite(background) else float(np.nanmin(rates)) if read.any() else 0
    high = float(np.nanmax(rates)) if read.any() else low + 1.0
    return rates, rate_colours(rates, low, high)


def save_gamma_map(gamma_map: GammaMap, folder: str | os.PathLike[str]) -> list[Path]:
    """Write :data:`MAP_FILES` into ``folder`` (each atomically); the paths written."""
    out = Path(folder)
    rates, colours = map_colours(gamma_map)
    background = gamma_map.background()
    read = np.isfinite(rates)
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer, points_mm=gamma_map.points.reshape(*gamma_map.grid_shape, 3),
        pixels=gamma_map.pixels.reshape(*gamma_map.grid_shape, 2), rate_cps=rates,
        weight=gamma_map.weight.reshape(gamma_map.grid_shape),
        exposure_s=gamma_map.exposure.reshape(gamma_map.grid_shape),
        background_cps=np.float64(background), step_px=np.int64(gamma_map.step),
        K=np.asarray(gamma_map.camera.K, np.float64))
    write_bytes_atomic(out / "gamma_map.npz", buffer.getvalue())
    write_ply(out / "gamma_map.ply", gamma_map.points.reshape(*gamma_map.grid_shape, 3)[read],
              colours[read])
    picture = np.where(read[..., None], colours, 0).astype(np.uint8)
    size = (gamma_map.camera.width, gamma_map.camera.height)
    picture = cv2.resize(picture, size, interpolation=cv2.INTER_NEAREST)
    with atomic_path(out / "gamma_map.png") as tmp:
        if not cv2.imwrite(str(tmp), picture[..., ::-1]):
            raise OSError(f"cannot write {out / 'gamma_map.png'}")
    return [out / name for name in MAP_FILES]
