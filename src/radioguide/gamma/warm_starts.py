"""The last source fits about map's peaks: the start of the next refresh's fits.

A live map refits each hot spot's source on every refresh though only a few readings are new.
Where the last fit about a map's peak was sharper than the grid (placed between the cells,
:meth:`radioguide.gamma.source_fit.SourceFit._refined`), the next one starts from that place:
a cheaper check that it is still beside the sub-grid's best, then the fit between the cells,
without the band of candidates about it. The check is made again only once the readings
near the peak have grown by ``recheck_growth`` since the last one: between checks, readings
only add up, and the fit between the cells follows a place that drifts (it moves to the
neighbouring candidate nearest its minimum). And a fit is not made again at all while the
readings near its peak grew by less than ``refit_growth`` and the peak stayed put: the kept
one stands for it (its marker fused again with the map's peak).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["Fit", "Kept", "WarmStarts"]


# a fit's likelihood: its mean surface point (3,) and covariance (3, 3), mm, the source (3,),
# its depth (mm) and amplitude
Fit = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, float]


class Kept(NamedTuple):
    """The last fit about a map's peak."""

    peak: NDArray[np.float64]  # (3,) the map's peak it was fitted about, mm
    place: tuple[int, int] | None  # a sharp fit's (cell, depth index); None: not sharp
    checked_readings: int  # the readings near the peak when the place was last checked
    fit: Fit
    fitted_readings: int  # the readings near the peak in that fit


class WarmStarts:
    """The last fits about map's peaks, each kept by the peak it was fitted about.

    Args:
        within_mm: A place is the start of a fit about a peak this near the one it was kept
            by (mm): less than the least separation of two hot spots' peaks, so another hot
            spot never starts from it.
        capacity: At most this many fits are kept (the oldest go first).
        recheck_growth: A kept place is checked again once the readings near its peak are
            this share more than when it was last checked (0: on every fit).
        refit_growth: A kept fit stands for the next (:meth:`fresh`) while the readings near
            its peak are at most this share more than it had (0: never)...
        refit_within_mm: ...and the peak is within this of the one it was fitted about, mm.
    """

    def __init__(self, within_mm: float, capacity: int, recheck_growth: float = 0.0,
                 refit_growth: float = 0.0, refit_within_mm: float = 0.0) -> None:
        self.within_mm = within_mm
        self.capacity = capacity
        self.recheck_growth = recheck_growth
        self.refit_growth = refit_growth
        self.refit_within_mm = refit_within_mm
        self._kept: list[Kept] = []

    def __len__(self) -> int:
        return len(self._kept)

    def near(self, peak: NDArray[np.float64]) -> Kept | None:
        """The fit kept by the peak nearest ``peak``.

        Args:
            peak: A map's peak (3,), mm.

        Returns:
            The kept fit, or None where no peak kept one within ``within_mm`` of it.
        """
        if not self._kept:
            return None
        gaps = [float(np.linalg.norm(k.peak - peak)) for k in self._kept]
        nearest = int(np.argmin(gaps))
        return self._kept[nearest] if gaps[nearest] <= self.within_mm else None

    def fresh(self, kept: Kept, peak: NDArray[np.float64], readings: int) -> bool:
        """Whether a kept fit stands for a fit about ``peak`` (3,), ``readings`` near it now.

        A share ``g`` more readings moves a likelihood's mean by about ``sqrt(g)`` of its
        width (its standard error) and narrows it by ``g / 2``: the fit is made again once
        they are ``refit_growth`` more, or the peak moved.
        """
        return (self.refit_growth > 0.0
                and readings <= kept.fitted_readings * (1.0 + self.refit_growth)
                and float(np.linalg.norm(kept.peak - peak)) <= self.refit_within_mm)

    @staticmethod
    def beside(place: tuple[int, int], best: int, step: int, width: int) -> bool:
        """Whether a kept place is still the fit's: its cell within a step of the best.

        Args:
            place: The kept place (cell's flat index, depth index).
            best: The cell (flat index) where a sub-grid's fit was best...
            step: ...on a sub-grid of this step: the place's cell must be within this many
                rows and columns.
            width: The grid's columns.
        """
        (r0, c0), (r1, c1) = divmod(place[0], width), divmod(best, width)
        return max(abs(r0 - r1), abs(c0 - c1)) <= step

    def due(self, kept: Kept, readings: int) -> bool:
        """Whether a kept place is to be checked again, ``readings`` now near its peak."""
        return readings > kept.checked_readings * (1.0 + self.recheck_growth)

    def keep(self, peak: NDArray[np.float64], place: tuple[int, int] | None,
             checked_readings: int, fit: Fit, fitted_readings: int) -> None:
        """Keep a fit about ``peak`` (3,), mm; it replaces any kept by a peak within ``within_mm``.

        Args:
            peak: The map's peak the fit was about.
            place: A sharp fit's (cell, depth index), the next one's start; None: not sharp.
            checked_readings: The readings near the peak when the place was found or checked.
            fit: The fit's likelihood, source and amplitude.
            fitted_readings: The readings near the peak in the fit.
        """
        self.forget(peak)
        if len(self._kept) >= self.capacity:
            self._kept.pop(0)
        self._kept.append(Kept(np.array(peak, dtype=np.float64), place, checked_readings,
                               fit, fitted_readings))

    def forget(self, peak: NDArray[np.float64]) -> None:
        """Drop the fits kept by peaks within ``within_mm`` of ``peak`` (3,), mm."""
        self._kept = [k for k in self._kept
                      if float(np.linalg.norm(k.peak - peak)) > self.within_mm]

    def clear(self) -> None:
        """Drop every place (the cells or the readings were replaced)."""
        self._kept.clear()
