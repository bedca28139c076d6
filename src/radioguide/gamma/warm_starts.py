"""Where the last sharp source fits were placed: the start of the next refresh's fits.

A live map refits each hot spot's source on every refresh though only a few readings are new.
Where the last fit about a map's peak was sharper than the grid (placed between the cells,
:meth:`radioguide.gamma.source_fit.SourceFit._refined`), the next one starts from that place:
a cheaper check that it is still beside the sub-grid's best, then the fit between the cells,
without the band of candidates about it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["WarmStarts"]


class WarmStarts:
    """Places of the last sharp fits, each kept by the map's peak it was fitted about.

    Args:
        within_mm: A place is the start of a fit about a peak this near the one it was kept
            by (mm): less than the least separation of two hot spots' peaks, so another hot
            spot never starts from it.
        capacity: At most this many places are kept (the oldest go first).
    """

    def __init__(self, within_mm: float, capacity: int) -> None:
        self.within_mm = within_mm
        self.capacity = capacity
        self._kept: list[tuple[NDArray[np.float64], tuple[int, int]]] = []

    def __len__(self) -> int:
        return len(self._kept)

    def near(self, peak: NDArray[np.float64]) -> tuple[int, int] | None:
        """The place (cell's flat index, depth index) kept by the peak nearest ``peak``.

        Args:
            peak: A map's peak (3,), mm.

        Returns:
            The place, or None where no peak kept within ``within_mm`` of it.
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

    def keep(self, peak: NDArray[np.float64], place: tuple[int, int]) -> None:
        """Keep ``place`` (cell, depth index) for fits about ``peak`` (3,), mm.

        It replaces any place kept by a peak within ``within_mm``.
        """
        self.forget(peak)
        if len(self._kept) >= self.capacity:
            self._kept.pop(0)
        self._kept.append((np.array(peak, dtype=np.float64), place))

    def forget(self, peak: NDArray[np.float64]) -> None:
        """Drop the places kept by peaks within ``within_mm`` of ``peak`` (3,), mm."""
        self._kept = [(p, at) for p, at in self._kept
                      if float(np.linalg.norm(p - peak)) > self.within_mm]

    def clear(self) -> None:
        """Drop every place (the cells or the readings were replaced)."""
        self._kept.clear()
