"""Temporal smoothing of probe poses with the One-Euro filter.

G. Casiez, N. Roussel and D. Vogel, "1 Euro filter: a simple speed-based low-pass filter for
noisy input in interactive systems", CHI 2012. A first-order low-pass whose cutoff rises with
speed: still poses are smoothed strongly, fast motion passes with little lag. Each output
depends on the current measurement (no frame is held back), so the filter adds less than one
frame of lag. Translation is filtered per axis; rotation in the tangent space of the last
output (a step towards the new rotation along the geodesic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.se3 import axis_angle_to_matrix, matrix_to_axis_angle

__all__ = ["OneEuroPoseFilter"]


def _alpha(cutoff_hz: float, dt: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / dt)


@dataclass
class OneEuroPoseFilter:
    """Smooths a stream of ``T_cam_probe``.

    Attributes:
        min_cutoff_hz: Cutoff when still (lower: smoother, more lag at low speed).
        beta: Speed coefficient (higher: less lag when moving).
        d_cutoff_hz: Cutoff of the speed estimate.
        reset_jump_mm: A jump larger than this (mm, or the same in degrees for rotation)
            restarts the filter instead of smoothing across it.
    """

    min_cutoff_hz: float = 1.0
    beta: float = 0.2
    d_cutoff_hz: float = 5.0
    reset_jump_mm: float = 20.0

    def __post_init__(self) -> None:
        self._T: NDArray[np.float64] | None = None
        self._t: float | None = None
        self._speed = np.zeros(2)  # filtered translation (mm/s) and rotation (deg/s) speeds

    def reset(self) -> None:
        """Forget the history (e.g. when the probe is lost)."""
        self._T = None
        self._t = None
        self._speed = np.zeros(2)

    def __call__(self, T: NDArray[np.float64], time_s: float) -> NDArray[np.float64]:
        """Filter one pose.

        Args:
            T: (4, 4) measured pose (NaN resets the filter and is returned as is).
            time_s: Its time stamp, s.

        Returns:
            (4, 4) the smoothed pose.
        """
        if not np.all(np.isfinite(T)):
            self.reset()
            return T
        if self._T is None or self._t is None or time_s <= self._t:
            self._T, self._t = T.copy(), time_s
            return T.copy()
        dt = time_s - self._t
        prev = self._T
        dtrans = T[:3, 3] - prev[:3, 3]
        drot = matrix_to_axis_angle(prev[:3, :3].T @ T[:3, :3])
        jump = max(float(np.linalg.norm(dtrans)), math.degrees(float(np.linalg.norm(drot))))
        if jump > self.reset_jump_mm:
            self._T, self._t = T.copy(), time_s
            self._speed = np.zeros(2)
            return T.copy()
        raw_speed = np.array([np.linalg.norm(dtrans), math.degrees(np.linalg.norm(drot))]) / dt
        a_d = _alpha(self.d_cutoff_hz, dt)
        self._speed = a_d * raw_speed + (1 - a_d) * self._speed
        a_t = _alpha(self.min_cutoff_hz + self.beta * self._speed[0], dt)
        a_r = _alpha(self.min_cutoff_hz + self.beta * self._speed[1], dt)
        out = np.eye(4)
        out[:3, 3] = prev[:3, 3] + a_t * dtrans
        out[:3, :3] = prev[:3, :3] @ axis_angle_to_matrix(a_r * drot)
        self._T, self._t = out, time_s
        return out.copy()
