"""The tracker's answer for one frame: detected or not, the pose, how well it is fixed."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

__all__ = ["TrackResult"]

_NAN_T = np.full((4, 4), np.nan)


@dataclass
class TrackResult:
    """The tracker's answer for one frame (left camera frame, mm).

    Attributes:
        detected: Whether a pose was found.
        tracked_by: ``"detection"``, ``"optical_flow"`` or ``"none"``.
        T_cam_probe: (4, 4) probe pose (NaN when not detected).
        reproj_err_px: RMS reprojection error (NaN when not detected).
        pattern: Patterns used: ``"dots"``, ``"vertices"``, ``"both"`` or ``"none"``.
        n_features: Number of features the pose rests on.
        quality: In [0, 1]: support, fit, stripe agreement and how tightly the features fix
            the tip (first-order spread) together (0 when lost).
        image_points: (N, 2) the features used.
    """

    detected: bool
    tracked_by: str
    T_cam_probe: NDArray[np.float64] = field(default_factory=lambda: _NAN_T.copy())
    reproj_err_px: float = math.nan
    pattern: str = "none"
    n_features: int = 0
    quality: float = 0.0
    image_points: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def tip_mm(self) -> NDArray[np.float64]:
        """(3,) the probe tip in the camera frame."""
        return self.T_cam_probe[:3, 3].copy()

    @property
    def axis_dir(self) -> NDArray[np.float64]:
        """(3,) unit probe axis in the camera frame (towards the tissue)."""
        return self.T_cam_probe[:3, 2].copy()

    def in_probe_frame(self, T_marker_probe: NDArray[np.float64]) -> TrackResult:
        """The same answer with the marker's pose turned into the probe's.

        Args:
            T_marker_probe: (4, 4) the probe's frame in the marker's (a calibrated
                ``marker.json``: :attr:`radioguide.marker.MarkerFile.T_marker_probe`).

        Returns:
            A copy whose ``T_cam_probe`` is ``T_cam_marker @ T_marker_probe``.
        """
        return replace(self, T_cam_probe=self.T_cam_probe @ T_marker_probe)
