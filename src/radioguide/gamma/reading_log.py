"""The readings a gamma map holds, as growing arrays: appended in O(1), read without copying.

A session adds one reading per frame for an hour (90 000 at 25 frames/s); the map's hot-spot
search reads all of them every few frames. Kept as Python tuples, every search turned them
into arrays again (O(n) interpreter work) and each took ~600 bytes; here each is 12 float64
(96 bytes) in arrays that double when full, and the median sensing distance (the measured
background's normalisation) is kept up to date by two heaps instead of sorted anew.

The queries (readings that sensed near a point, or whose cone may reach it) are incremental:
asked again about the same point, only the readings added since are looked at. A query about a
new point looks only at the answer of a wider query about the nearest point of a grid
(``_ANCHOR_GRIDS_MM``, 4 mm), which holds every reading the narrow one can find and is itself
kept and incremental, and that one in turn among a wider one's about a coarser grid (32 mm):
a hot spot whose marker drifts looks at the readings near it, and all of a session's readings
are looked at again only when a marker moves to another part of the tissue.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["ReadingLog"]

_KEPT_QUERIES = 128  # answers kept for the queries asked again (a few per hot spot)
# a query about a point looks among the answer of one about the nearest point of a grid this
# fine, widened by the farthest a point lies from its grid point (half the cell's diagonal),
# and that one among one about a coarser grid's point
_ANCHOR_GRIDS_MM = (4.0, 32.0)

# a query's test: which of some readings (a slice or indices) pass
_Test = Callable[[slice | NDArray[np.intp]], NDArray[np.bool_]]


class _RunningMedian:
    """The median of a growing set of numbers (two heaps: O(log n) per number)."""

    def __init__(self) -> None:
        self._low: list[float] = []  # the smaller half, negated (a max-heap)
        self._high: list[float] = []  # the larger half

    def add(self, x: float) -> None:
        if self._low and x > -self._low[0]:
            heapq.heappush(self._high, x)
        else:
            heapq.heappush(self._low, -x)
        if len(self._low) > len(self._high) + 1:
            heapq.heappush(self._high, -heapq.heappop(self._low))
        elif len(self._high) > len(self._low):
            heapq.heappush(self._low, -heapq.heappop(self._high))

    def middle(self) -> tuple[float, float]:
        """The two middle numbers (the same one twice for an odd count)."""
        lo = -self._low[0]
        return (lo, lo) if len(self._low) > len(self._high) else (lo, self._high[0])

    def clear(self) -> None:
        self._low.clear()
        self._high.clear()


class ReadingLog:
    """Readings in the map's reference frame: counts, dwell, tip, axis, sensing point, distance.

    Attributes:
        n: Readings held.
    """

    def __init__(self, capacity: int = 1024) -> None:
        self._data = np.zeros((capacity, 12))
        self.n = 0
        self._median = _RunningMedian()
        # the answers of recent queries: {query: (candidates looked at, indices found)}
        self._queries: dict[tuple[object, ...], tuple[int, NDArray[np.intp]]] = {}
        self._tested = 0  # candidates the queries have tested, all told

    def append(self, counts: float, dwell_s: float, tip: NDArray[np.float64],
               axis: NDArray[np.float64], hit: NDArray[np.float64], distance_mm: float) -> None:
        """Add one reading (tip, unit axis and sensing point (3,), mm)."""
        if self.n == len(self._data):
            grown = np.zeros((2 * len(self._data), 12))
            grown[:self.n] = self._data[:self.n]
            self._data = grown
        row = self._data[self.n]
        row[0], row[1], row[11] = counts, dwell_s, distance_mm
        row[2:5], row[5:8], row[8:11] = tip, axis, hit
        self.n += 1
        self._median.add(float(distance_mm))

    def sensed_within(self, point: NDArray[np.float64], radius_mm: float) -> NDArray[np.intp]:
        """Indices (ascending) of the readings whose sensing point lies within ``radius_mm``.

        Of a point (3,), mm. Incremental (the module's docstring).
        """
        def test(centre: NDArray[np.float64], radius: float) -> _Test:
            return lambda rows: np.linalg.norm(self.hits[rows] - centre, axis=1) <= radius

        return self._query("sensed", point, radius_mm, test)

    def aimed_within(self, point: NDArray[np.float64], radius_mm: float, half_angle_rad: float
                     ) -> NDArray[np.intp]:
        """Indices (ascending) of the readings whose cone may reach within ``radius_mm`` of a point.

        The cone: ``half_angle_rad`` about the axis, widened by the angle the radius subtends
        from the tip (it meets the ball about the point). Incremental (the module's docstring).
        """
        half = half_angle_rad + 1e-6
        cos_half, sin_half = math.cos(half), math.sin(half)

        def test(centre: NDArray[np.float64], radius: float) -> _Test:
            def passes(rows: slice | NDArray[np.intp]) -> NDArray[np.bool_]:
                v = centre - self.tips[rows]
                d = np.maximum(np.linalg.norm(v, axis=1), 1e-9)
                # angle <= half + asin(s), s = min(1, r / d), as cosines (both angles within
                # [0, pi]; no arccos or arcsin: a query of an hour's readings is a few ms):
                # cos(half + asin s) = cos(half) sqrt(1 - s^2) - sin(half) s
                s = np.minimum(1.0, radius / d)
                root = np.sqrt(1.0 - s * s)
                least = cos_half * root - sin_half * s
                if cos_half < 0.0:  # a cone wider than a half-space: the sum may pass pi
                    least[root < -cos_half] = -1.0
                return np.einsum("rk,rk->r", v, self.axes[rows]) >= least * d
            return passes

        return self._query("aimed", point, radius_mm, test, half_angle_rad)

    def _query(self, kind: str, point: NDArray[np.float64], radius_mm: float,
               test: Callable[[NDArray[np.float64], float], _Test], *extra: float,
               level: int = 0) -> NDArray[np.intp]:
        """A query's answer among the answer of the wider one about its grid point.

        ``test(centre, radius)``: the query's test about a centre. Whatever the query finds
        within ``radius_mm`` of ``point``, the wider one finds within ``radius_mm`` plus half
        the grid cell's diagonal of the grid point (the ball about the point lies in the ball
        about the grid point); past the coarsest grid, among every reading.
        """
        among = None
        if level < len(_ANCHOR_GRIDS_MM):
            grid = _ANCHOR_GRIDS_MM[level]
            anchor = np.round(point / grid) * grid
            among = self._query(kind, anchor, radius_mm + 0.5 * math.sqrt(3.0) * grid + 1e-6,
                                test, *extra, level=level + 1)
        return self._incremental((kind, point.tobytes(), radius_mm, *extra), among,
                                 test(point, radius_mm))

    def _incremental(self, key: tuple[object, ...], among: NDArray[np.intp] | None,
                     test: _Test) -> NDArray[np.intp]:
        """The readings (of ``among``, ascending; None: all) that pass ``test``, kept by key.

        Asked again, only the candidates added since the last time are tested.
        """
        checked, found = self._queries.pop(key, (0, np.zeros(0, np.intp)))
        total = self.n if among is None else len(among)
        if checked < total:
            rows: slice | NDArray[np.intp] = (slice(checked, total) if among is None
                                              else among[checked:])
            self._tested += total - checked
            passed = np.nonzero(test(rows))[0]
            found = np.concatenate([found, checked + passed if among is None
                                    else among[checked:][passed]])
        if len(self._queries) >= _KEPT_QUERIES:
            self._queries.pop(next(iter(self._queries)))
        self._queries[key] = (total, found)
        return found

    @property
    def nbytes(self) -> int:
        """Bytes held for the readings: the arrays' capacity, the median's heaps, the queries'."""
        queries = sum(int(found.nbytes) for _, found in self._queries.values())
        return int(self._data.nbytes) + 32 * self.n + queries  # heaps: a slot and a float each

    def clear(self) -> None:
        """Forget every reading."""
        self.n = 0
        self._median.clear()
        self._queries.clear()

    @property
    def counts(self) -> NDArray[np.float64]:
        """(n,) counts of each reading (a view)."""
        return self._data[:self.n, 0]

    @property
    def dwell_s(self) -> NDArray[np.float64]:
        """(n,) dwell of each reading, s."""
        return self._data[:self.n, 1]

    @property
    def tips(self) -> NDArray[np.float64]:
        """(n, 3) probe tips, mm."""
        return self._data[:self.n, 2:5]

    @property
    def axes(self) -> NDArray[np.float64]:
        """(n, 3) unit probe axes."""
        return self._data[:self.n, 5:8]

    @property
    def hits(self) -> NDArray[np.float64]:
        """(n, 3) sensing points (where the axis met the surface), mm."""
        return self._data[:self.n, 8:11]

    @property
    def distance_mm(self) -> NDArray[np.float64]:
        """(n,) tip-to-surface distance of each reading, mm."""
        return self._data[:self.n, 11]

    def middle_distances(self) -> tuple[float, float]:
        """The two middle sensing distances, mm (one twice for an odd count; NaN with none)."""
        return self._median.middle() if self.n else (float("nan"), float("nan"))
