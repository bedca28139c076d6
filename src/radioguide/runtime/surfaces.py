"""Surface sources of a session: stereo matching (SGBM + WLS), or a trained depth network."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.stereo import StereoRig
from radioguide.surface.depth_map import SurfaceEstimate
from radioguide.surface.learned import DepthPredictor
from radioguide.surface.stereo import RectifiedGrid, StereoConfig, StereoDepth

__all__ = ["NetworkSurface", "StereoSurface"]


class StereoSurface:
    """The surface from stereo matching of each pair.

    Uses :class:`~radioguide.surface.stereo.StereoDepth`.

    Args:
        rig: The stereo calibration.
        config: Matcher settings.
        depth_margin: Updates (after the first estimate) search only the depths the current
            surface spans (0.5-99.5th percentile), widened by this fraction each way (None:
            the whole configured range every time).
        cross_check: Updates match the right view back against the left too (the first
            estimate always does).
    """

    name = "stereo"
    needs_right = True
    matches_rows = True

    def __init__(self, rig: StereoRig, config: StereoConfig | None = None,
                 depth_margin: float | None = 0.25, cross_check: bool = True) -> None:
        self.rig = rig
        self.config = config or StereoConfig()
        self.depth_margin = depth_margin
        self.cross_check = cross_check
        self._matcher: StereoDepth | None = None  # built on first use (rectification maps)

    def _search_range(self, current: SurfaceEstimate | None) -> tuple[float, float] | None:
        """The depths an update searches: the current surface's, with the margin."""
        if current is None or self.depth_margin is None:
            return None
        z = current.depth[::4, ::4]
        z = z[np.isfinite(z) & (z > 0)]
        if z.size == 0:
            return None
        near, far = np.percentile(z, [0.5, 99.5])
        return float(near) / (1.0 + self.depth_margin), float(far) * (1.0 + self.depth_margin)

    def estimate(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None,
                 current: SurfaceEstimate | None, rows: tuple[int, int] | None
                 ) -> SurfaceEstimate:
        """Stereo depth of the pair (of ``rows`` only when given).

        Raises:
            DataError: Without a right image.
        """
        if right is None:
            raise DataError("stereo matching needs the right image")
        if self._matcher is None:
            self._matcher = StereoDepth(self.rig, self.config)
        return self._matcher.compute(left, right, self._search_range(current),
                                     current is None or self.cross_check, rows)


class NetworkSurface:
    """The surface from a trained depth network (mono, or stereo for SADepth).

    Args:
        rig: The stereo calibration (the network runs on the rectified left grid).
        network: Gives the depth in mm on the rectified left grid (e.g.
            :class:`radioguide.depth.NetworkDepth`).
    """

    name = "learned"
    needs_right = False  # runs on every frame (a stereo network is refused for mono input)
    matches_rows = False

    def __init__(self, rig: StereoRig, network: DepthPredictor) -> None:
        self.rig = rig
        self.network = network
        self._grid: RectifiedGrid | None = None

    def estimate(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None,
                 current: SurfaceEstimate | None, rows: tuple[int, int] | None
                 ) -> SurfaceEstimate:
        """The network's depth, moved from the rectified grid to the left image's grid."""
        if self._grid is None:
            self._grid = RectifiedGrid(self.rig)
        rect = self._grid.rect
        if right is None:
            rect_left = cv2.remap(left, *rect.map_left, cv2.INTER_LINEAR)
            rect_right = None
        else:
            rect_left, rect_right = rect.remap(left, right)
        z = np.asarray(self.network.predict(rect_left, rect_right), dtype=np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            disparity = np.where(z > 0, rect.focal_px * rect.baseline_mm / z, np.nan)
        depth = self._grid.left_depth(disparity.astype(np.float32))
        return SurfaceEstimate(depth, self.rig.left, "learned")
