"""Temporal fusion of depth maps of a still scene (the camera not moving, tools moving).

Per pixel a running mean of the depths that agree with it: a new depth within ``tol`` of the
mean is averaged in (noise falls with the number of frames); a nearer one is a tool passing in
front and is ignored; a farther one is tissue uncovered by a tool that has moved away, and
replaces the mean. Holes are filled as soon as a frame sees the pixel.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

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
        self._camera = None
        self.frames = 0

    def add(self, surface: SurfaceEstimate) -> SurfaceEstimate:
        """Fuse one more surface; returns the fused surface so far."""
        d = surface.depth.astype(np.float64)
        if self._sum is None or self._n is None:
            self._sum, self._n = np.zeros_like(d), np.zeros_like(d)
            self._camera = surface.camera
        mean = np.divide(self._sum, self._n, out=np.zeros_like(d), where=self._n > 0)
        seen = d > 0
        empty = seen & (self._n == 0)
        same = seen & (self._n > 0) & (np.abs(d - mean) <= self.tol_mm)
        farther = seen & (self._n > 0) & (d > mean + self.tol_mm)
        self._sum[same] += d[same]
        self._n[same] += 1
        reset = empty | farther
        self._sum[reset] = d[reset]
        self._n[reset] = 1
        self.frames += 1
        return self.surface(surface.method)

    def surface(self, method: str = "fused") -> SurfaceEstimate:
        """The fused surface."""
        assert self._sum is not None and self._n is not None and self._camera is not None
        mean = np.divide(self._sum, self._n, out=np.zeros_like(self._sum), where=self._n > 0)
        return SurfaceEstimate(mean.astype(np.float32), self._camera, f"{method}+fused")
