"""Where the last sharp source fits were placed: the start of the next refresh's fits.

A live map refits each hot spot's source on every refresh though only a few readings are new.
Where the last fit about a map's peak was sharper than the grid (placed between the cells,
:meth:`radioguide.gamma.source_fit.SourceFit._refined`), the next one starts from that place:
a cheaper check that it is still beside the sub-grid's best, then the fit between the cells,
without the band of candidates about it. The check is made again only once the readings
near the peak have grown by ``recheck_growth`` since the last one: between checks, readings
only add up, and the fit between the cells follows a place that drifts (it moves to the
neighbouring candidate nearest its minimum).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["Kept", "WarmStarts"]


class Kept(NamedTuple):
    """A kept place and the readings near its peak when it was last checked."""

    place: tuple[int, int]  # (cell's flat index, depth index)
    checked_readings: int


class WarmStarts:
    """Places of the last sharp fits, each kept by the map's peak it was fitted about.

    Args:
        within_mm: A place is the start of a fit about a peak this near the one it was kept
            by (mm): less than the least separation of two hot spots' peaks, so another hot
            spot never starts from it.
        capacity: At most this many places are kept (the oldest go first).
        recheck_growth: A kept place is checked again once the readings near its peak are
            this share more than when it was last checked (0: on every fit).
    """

    def __init__(self, within_mm: float, capacity: int, recheck_growth: float = 0.0) -> None:
        self.within_mm = within_mm
        self.capacity = capacity
        self.recheck_growth = recheck_growth
        self._kept: list[tuple[NDArray[np.float64], Kept]] = []

    def __len__(self) -> int:
        return len(self._kept)

    def near(self, peak: NDArray[np.float64]) -> Kept | None:
        """The place kept by the peak nearest ``peak``.

        Args:
            peak: A map's peak (3,), mm.

        Returns:
            The place and its readings at the last check, or None where no peak kept within
            ``within_mm`` of it.
        """
        if not self._kept:
            return None
        gaps = [float(np.linalg.norm(p - peak)) for p, _ in self._kept]
        nearest = int(np.argmin(gaps))
        return self._kept[nearest][1] if gaps[nearest] <= self.within_mm else None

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

    def keep(self, peak: NDArray[np.float64], place: tuple[int, int],
             checked_readings: int) -> None:
        """Keep ``place`` (cell, depth index) for fits about ``peak`` (3,), mm.

        ``checked_readings``: the readings near the peak when the place was found or checked.
        It replaces any place kept by a peak within ``within_mm``.
        """
        self.forget(peak)
        if len(self._kept) >= self.capacity:
            self._kept.pop(0)
        self._kept.append((np.array(peak, dtype=np.float64), Kept(place, checked_readings)))

    def forget(self, peak: NDArray[np.float64]) -> None:
        """Drop the places kept by peaks within ``within_mm`` of ``peak`` (3,), mm."""
        self._kept = [(p, at) for p, at in self._kept
                      if float(np.linalg.norm(p - peak)) > self.within_mm]

    def clear(self) -> None:
        """Drop every place (the cells or the readings were replaced)."""
        self._kept.clear()
