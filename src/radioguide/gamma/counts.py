"""A count-rate model of a collimated laparoscopic gamma probe over 99mTc sources.

    lambda = sum_sources S0 * A(t) * d0^2 / (d + d0)^2 * exp(-mu * s) * R(theta) + B

- ``A(t) = A0 * 2^(-t / T_half)``, T_half = 6.01 h for 99mTc (NNDC, ENSDF);
- ``d`` the distance from the probe's front face to the source, ``d0`` ~ 4 mm the effective
  depth of the crystal behind the face (so the rate stays finite in contact);
- ``mu`` ~ 0.15 /cm the linear attenuation of soft tissue at 140 keV (NIST XCOM, water:
  0.154 /cm) and ``s`` the tissue path from the source to the surface towards the probe
  (approximated by the source's depth over the cosine of the angle to the surface normal);
- ``R(theta)`` the collimator's angular response, a Gaussian of FWHM ~ 40 deg about the axis
  (SENSEI-like; M. Tsai et al. / Lightpoint Medical product data: 30-50 deg);
- ``S0`` ~ 1e4 cps/MBq at contact, the order of laparoscopic probes' sensitivity
  (e.g. Povoski et al., World J. Surg. Oncol. 2009 review: 1e3-1e5 cps/MBq);
- ``B`` the background rate (cps).

Counts over a dwell ``T`` are Poisson(lambda T). The model is ours; its defaults are the
literature's orders of magnitude, not a calibration of any device.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["TC99M_HALF_LIFE_S", "CountModel", "SourceInCamera", "decay_factor"]

TC99M_HALF_LIFE_S = 6.01 * 3600.0


def decay_factor(elapsed_s: float, half_life_s: float = TC99M_HALF_LIFE_S) -> float:
    """Fraction of the activity left after ``elapsed_s``."""
    return float(2.0 ** (-elapsed_s / half_life_s))


@dataclass(frozen=True)
class SourceInCamera:
    """A source in the camera frame (what the count model needs).

    Attributes:
        position_mm: (3,) centre, camera frame.
        depth_mm: Depth below the tissue surface straight above it.
        activity_mbq: Activity at time 0.
        surface_normal: (3,) unit outward tissue normal above it, camera frame.
    """

    position_mm: NDArray[np.float64]
    depth_mm: float
    activity_mbq: float
    surface_normal: NDArray[np.float64]


@dataclass(frozen=True)
class CountModel:
    """Probe sensitivity and background.

    Attributes:
        sensitivity_cps_per_mbq: S0, count rate per MBq at contact on the axis.
        d0_mm: Effective crystal depth behind the front face.
        mu_per_mm: Tissue attenuation at 140 keV (0.015 /mm = 0.15 /cm).
        fwhm_deg: Angular response FWHM.
        background_cps: Background rate B.
        half_life_s: Half-life of the tracer.
    """

    sensitivity_cps_per_mbq: float = 1.0e4
    d0_mm: float = 4.0
    mu_per_mm: float = 0.015
    fwhm_deg: float = 40.0
    background_cps: float = 20.0
    half_life_s: float = TC99M_HALF_LIFE_S

    @property
    def sigma_rad(self) -> float:
        """Standard deviation of the Gaussian angular response, radians."""
        return math.radians(self.fwhm_deg) / (2.0 * math.sqrt(2.0 * math.log(2.0)))

    def angular_response(self, theta_rad: ArrayLike) -> NDArray[np.float64]:
        """R(theta): 1 on the axis, 0.5 at half the FWHM."""
        th = np.asarray(theta_rad, dtype=np.float64)
        return np.exp(-0.5 * (th / self.sigma_rad) ** 2)

    def geometric(self, distance_mm: ArrayLike) -> NDArray[np.float64]:
        """The distance term d0^2 / (d + d0)^2 (1 at contact)."""
        d = np.asarray(distance_mm, dtype=np.float64)
        return self.d0_mm ** 2 / (d + self.d0_mm) ** 2

    def rate(self, tip_mm: ArrayLike, axis_dir: ArrayLike, sources: Sequence[SourceInCamera],
             elapsed_s: float = 0.0, background: bool = True) -> float:
        """Expected count rate (cps) for a probe pose.

        Args:
            tip_mm: (3,) front-face centre, camera frame.
            axis_dir: (3,) unit axis towards the tissue.
            sources: The sources, camera frame.
            elapsed_s: Time since the activities were measured.
            background: Add the background rate.

        Returns:
            lambda in counts per second.
        """
        tip = np.asarray(tip_mm, dtype=np.float64)
        a = np.asarray(axis_dir, dtype=np.float64)
        a = a / np.linalg.norm(a)
        total = self.background_cps if background else 0.0
        decay = decay_factor(elapsed_s, self.half_life_s)
        for s in sources:
            v = s.position_mm - tip
            d = float(np.linalg.norm(v))
            if d <= 0:
                continue
            theta = math.acos(float(np.clip(v @ a / d, -1.0, 1.0)))
            # tissue path towards the probe: depth over the cosine to the surface normal
            cos_n = max(float(-v @ s.surface_normal) / d, 0.2)
            path = s.depth_mm / cos_n
            total += (self.sensitivity_cps_per_mbq * s.activity_mbq * decay
                      * float(self.geometric(d)) * math.exp(-self.mu_per_mm * path)
                      * float(self.angular_response(theta)))
        return float(total)

    def sample(self, rate_cps: float, dwell_s: float, rng: np.random.Generator) -> int:
        """Poisson counts over a dwell time."""
        return int(rng.poisson(max(rate_cps, 0.0) * dwell_s))
