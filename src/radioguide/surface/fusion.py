"""Temporal fusion of depth maps of a still scene (the camera not moving, tools moving).

Per pixel a running mean of the depths that agree with it: a new depth within ``tol`` of the
mean is averaged in (noise falls with the number of frames); a nearer one is a tool passing in
front and is ignored; a farther one is tissue uncovered by a tool that has moved away, and
replaces the mean. Holes are filled as soon as a frame sees the pixel.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["DepthFusion"]


class DepthFusion:
    """Running fusion of surfaces on one camera's grid.

    Args:
        tol_mm: Largest difference from the running mean that is the same surface.
    """

    def __init__(self, tol_mm: float = 3.0) -> None:
        self.tol_mm = float(tol_mm)
        self._sum: NDArray[np.float64] | None = None
        self._n: NDArray[np.float64] | None = None
        self._mean: NDArray[np.float32] | None = None  # _sum / _n, 0 where never seen
        self._camera: PinholeCamera | None = None
        self.frames = 0

    def add(self, surface: SurfaceEstimate) -> SurfaceEstimate:
        """Fuse one more surface; returns the fused surface so far.

        Only the rows the new surface sees are touched (a stereo update of a band of rows
        costs in proportion to the band).
        """
        seen_rows = np.nonzero((surface.depth > 0).any(axis=1))[0]
        if self._sum is None or self._n is None or self._mean is None:
            self._sum = np.zeros(surface.depth.shape)
            self._n = np.zeros(surface.depth.shape)
            self._mean = np.zeros(surface.depth.shape, np.float32)
            self._camera = surface.camera
        if len(seen_rows):
            rows = slice(int(seen_rows[0]), int(seen_rows[-1]) + 1)
            d = surface.depth[rows].astype(np.float64)
            total, n = self._sum[rows], self._n[rows]
            mean = self._mean[rows]
            seen = d > 0
            empty = seen & (n == 0)
            same = seen & (n > 0) & (np.abs(d - mean) <= self.tol_mm)
            farther = seen & (n > 0) & (d > mean + self.tol_mm)
            total[same] += d[same]
            n[same] += 1
            reset = empty | farther
            total[reset] = d[reset]
            n[reset] = 1
            changed = same | reset
            mean[changed] = total[changed] / n[changed]
        self.frames += 1
        return self.surface(surface.method)

    def surface(self, method: str = "fused") -> SurfaceEstimate:
        """The fused surface."""
        assert self._mean is not None and self._camera is not None
        return SurfaceEstimate(self._mean.copy(), self._camera, f"{method}+fused")
