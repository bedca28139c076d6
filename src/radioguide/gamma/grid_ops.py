"""Operations on a gamma map's grid of cells: normals, smoothing with holes, boxes, subsets.

Helpers of :mod:`radioguide.gamma.gamma_map` and :mod:`radioguide.gamma.hot_spots`; the cells
are a (rows, cols) grid of surface points with NaN where the surface is unknown.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

__all__ = ["TRUNCATE", "SmoothedGrid", "evenly", "grid_normals", "quadratic_minimum", "smoothed",
           "smoothed_over", "thinned", "widened"]


# the map's Gaussians are cut at this many standard deviations (scipy's default 4: 0.006 % of
# the weight beyond; 3: 0.27 % on each axis, far below a map's Poisson noise, and a smoothing
# updated about a change of a few cells costs half as much)
TRUNCATE = 3.0


def grid_normals(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit normals of a grid of surface points (central differences), towards the camera.

    Cells without neighbours get the viewing direction's reverse.
    """
    p = np.pad(points, ((1, 1), (1, 1), (0, 0)), mode="edge")
    du = p[1:-1, 2:] - p[1:-1, :-2]
    dv = p[2:, 1:-1] - p[:-2, 1:-1]
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=2, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm
    bad = ~np.all(np.isfinite(n), axis=2)
    view = np.nan_to_num(points) / np.maximum(np.linalg.norm(np.nan_to_num(points), axis=2,
                                                             keepdims=True), 1e-9)
    n[bad] = -view[bad]
    flip = np.einsum("ijk,ijk->ij", n, np.nan_to_num(points)) > 0
    n[flip] *= -1
    return n


def smoothed(v: NDArray[np.float64], sigma_cells: float) -> NDArray[np.float64]:
    """A map with unread (NaN) cells smoothed by a Gaussian of the known cells only.

    The Gaussian is cut at ``TRUNCATE`` standard deviations.
    """
    known = np.isfinite(v)
    num = ndimage.gaussian_filter(np.where(known, v, 0.0), sigma_cells, truncate=TRUNCATE)
    den = ndimage.gaussian_filter(known.astype(float), sigma_cells, truncate=TRUNCATE)
    return num / np.maximum(den, 1e-9)


def widened(box: tuple[slice, slice], margin: int, shape: tuple[int, ...]
             ) -> tuple[slice, slice]:
    """A box of the grid widened by ``margin`` cells each way (within the grid)."""
    rs, cs = box
    return (slice(max(0, rs.start - margin), min(shape[0], rs.stop + margin)),
            slice(max(0, cs.start - margin), min(shape[1], cs.stop + margin)))


class SmoothedGrid:
    """``smoothed(v)`` on a grid's known cells, kept, and redone next time only where ``v`` changed.

    ``v`` may be given as ``base + scale * slope`` (a map's values shrunk towards a background
    ``scale`` that moves with every reading): the smoothing is linear in the known cells'
    values, so ``base`` and ``slope`` are smoothed and kept apart and a new ``scale`` costs
    one sum, where smoothing ``v`` would redo every cell.

    Exact on the known (finite) cells: a smoothed cell depends only on the input within the
    Gaussian's reach (``TRUNCATE`` standard deviations), so the cells that change lie in the
    changed cells' box widened by the reach, and all they depend on lies in that box widened
    once more (at the grid's edge both see the same reflection as the whole grid). The smoothing's
    numerators are redone where the values changed, its denominator (the smoothed mask of the
    known cells) only where cells became known. Only known cells are smoothed again; the
    values of unknown cells are left as they come (NaN or stale). New readings change the
    cells about where they sensed, and cells read for the first time are such changes too, so
    after an hour an update costs what it cost after a minute, where smoothing each hot
    region's box grows with the region.

    Args:
        sigma_cells: The Gaussian's standard deviation, cells.
    """

    def __init__(self, sigma_cells: float) -> None:
        self.sigma_cells = float(sigma_cells)
        self.reach = math.ceil(TRUNCATE * self.sigma_cells) + 2
        # the last call's base (and slope), its known cells' box, and the output (NaN beyond)
        self._inputs: tuple[NDArray[np.float64], ...] | None = None
        self._known_box = (slice(0, 0), slice(0, 0))
        self._out: NDArray[np.float64] = np.zeros((0, 0))
        # the smoothed base and slope over the known cells (zero elsewhere), and the mask's
        self._numerators: list[NDArray[np.float64]] = []
        self._denominator: NDArray[np.float64] = np.zeros((0, 0))

    def _update(self, known: NDArray[np.bool_], arrays: list[NDArray[np.float64] | None],
                outs: list[NDArray[np.float64]], box: tuple[slice, slice],
                known_box: tuple[slice, slice]) -> None:
        """Smooth again, where a change in ``box`` reaches, the known cells of ``arrays``.

        Each array is taken on the ``known`` cells, zero elsewhere (None: the mask itself).
        """
        shape = known.shape
        out = _within(widened(box, self.reach, shape), known_box)
        source = widened(out, self.reach, shape)
        inner = (slice(out[0].start - source[0].start, out[0].stop - source[0].start),
                 slice(out[1].start - source[1].start, out[1].stop - source[1].start))
        mask = known[source]
        for array, kept in zip(arrays, outs, strict=True):
            part = mask.astype(np.float64) if array is None else np.where(mask, array[source],
                                                                          0.0)
            kept[out] = ndimage.gaussian_filter(part, self.sigma_cells,
                                                truncate=TRUNCATE)[inner]

    def __call__(self, base: NDArray[np.float64], slope: NDArray[np.float64] | None = None,
                 scale: float = 0.0) -> NDArray[np.float64]:
        """(rows, cols) ``smoothed(base + scale * slope)`` on the known cells (finite ``base``).

        A view that the next call updates.

        Args:
            base: (rows, cols) the values, NaN on unknown cells (or, with ``slope``, their
                part that does not move with ``scale``).
            slope: Optional (rows, cols) the values' change per unit of ``scale``.
            scale: Its multiplier.
        """
        known = np.isfinite(base)
        if not known.any():
            self._inputs = None
            return np.full(base.shape, np.nan)
        known_box = _box(known)
        arrays = [base] if slope is None else [base, slope]
        last = self._inputs
        if last is None or last[0].shape != base.shape or len(last) != len(arrays):
            self._numerators = [np.zeros(base.shape) for _ in arrays]
            self._denominator = np.zeros(base.shape)
            self._update(known, [*arrays, None], [*self._numerators, self._denominator],
                         known_box, known_box)
            # the last inputs and the output, kept (unknown cells NaN: outside the known box)
            last = self._inputs = tuple(np.full(base.shape, np.nan) for _ in arrays)
            self._out = np.full(base.shape, np.nan)
            self._known_box = known_box
        else:
            # the cells that may have changed: those known now or at the last call
            work = _union(known_box, self._known_box)
            changed = _changed(base[work], last[0][work])
            if slope is not None:
                changed |= _changed(slope[work], last[1][work])
            if changed.any():
                self._update(known, list(arrays), self._numerators,
                             _offset(_box(changed), work), known_box)
            grown = known[work] != np.isfinite(last[0][work])
            if grown.any():
                self._update(known, [None], [self._denominator], _offset(_box(grown), work),
                             known_box)
        if known_box != self._known_box:  # cells beyond the new box are unknown
            for kept in (*last, self._out):
                kept[self._known_box] = np.nan
        for kept, array in zip(last, arrays, strict=True):
            kept[known_box] = array[known_box]
        self._known_box = known_box
        num = self._numerators[0][known_box]
        if slope is not None:
            num = num + scale * self._numerators[1][known_box]
        self._out[known_box] = num / np.maximum(self._denominator[known_box], 1e-9)
        return self._out


def _union(a: tuple[slice, slice], b: tuple[slice, slice]) -> tuple[slice, slice]:
    """The box holding two boxes (an empty one holds nothing)."""
    if a[0].stop <= a[0].start or a[1].stop <= a[1].start:
        return b
    if b[0].stop <= b[0].start or b[1].stop <= b[1].start:
        return a
    return (slice(min(a[0].start, b[0].start), max(a[0].stop, b[0].stop)),
            slice(min(a[1].start, b[1].start), max(a[1].stop, b[1].stop)))


def _offset(box: tuple[slice, slice], within: tuple[slice, slice]) -> tuple[slice, slice]:
    """A box found in the sub-grid ``within``, in the whole grid's rows and columns."""
    return (slice(box[0].start + within[0].start, box[0].stop + within[0].start),
            slice(box[1].start + within[1].start, box[1].stop + within[1].start))


def _changed(now: NDArray[np.float64], before: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Cells whose value changed (NaN to NaN is no change)."""
    return (now != before) & ~(np.isnan(now) & np.isnan(before))


def _box(mask: NDArray[np.bool_]) -> tuple[slice, slice]:
    """The bounding box of a grid's True cells (some must be True)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def _within(box: tuple[slice, slice], bounds: tuple[slice, slice]) -> tuple[slice, slice]:
    """``box`` clipped to ``bounds``."""
    return (slice(max(box[0].start, bounds[0].start), min(box[0].stop, bounds[0].stop)),
            slice(max(box[1].start, bounds[1].start), min(box[1].stop, bounds[1].stop)))


def smoothed_over(v: NDArray[np.float64], sigma_cells: float, labels: NDArray[np.int32],
                  grids: dict[float, SmoothedGrid],
                  parts: tuple[NDArray[np.float64], NDArray[np.float64], float] | None = None
                  ) -> NDArray[np.float64]:
    """``smoothed(v)`` on the labelled cells (``labels > 0``), -inf elsewhere.

    ``grids`` keeps one :class:`SmoothedGrid` per ``sigma_cells`` between calls, so that a call
    smooths again only about the cells that changed since the last one. ``parts``: ``v`` as
    ``(base, slope, scale)``, ``v = base + scale * slope`` (:class:`SmoothedGrid`).
    """
    grid = grids.get(sigma_cells)
    if grid is None:
        grid = grids[sigma_cells] = SmoothedGrid(sigma_cells)
    return np.where(labels > 0, grid(v) if parts is None else grid(*parts), -np.inf)


def evenly(indices: NDArray[np.intp], most: int | None) -> NDArray[np.intp]:
    """At most ``most`` of the indices, evenly spread over them (None: all)."""
    if most is None or len(indices) <= most:
        return indices
    return indices[np.round(np.linspace(0, len(indices) - 1, most)).astype(np.intp)]


def thinned(cells: NDArray[np.intp], width: int, most: int) -> tuple[NDArray[np.intp], int]:
    """Those of the cells on the finest sub-grid that keeps at most ``most`` of them.

    The sub-grid holds every s-th row and column; all cells when they are that few.

    Args:
        cells: Flat indices of cells of a grid ``width`` columns wide, ascending.
        width: The grid's columns.
        most: How many may be kept.

    Returns:
        The cells kept and the sub-grid's step s (1: all).
    """
    if len(cells) <= most:
        return cells, 1
    rows, cols = np.divmod(cells, width)
    s = math.ceil(math.sqrt(len(rows) / most))
    keep = (rows % s == 0) & (cols % s == 0)
    while keep.sum() > most:
        s += 1
        keep = (rows % s == 0) & (cols % s == 0)
    if not keep.any():
        keep[len(rows) // 2] = True
    return cells[keep], s


def quadratic_minimum(offsets: NDArray[np.float64], values: NDArray[np.float64],
                      reach: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The minimum of the quadratic fitted (least squares) to values sampled about a point.

    Sub-grid refinement of a minimum found on a grid (the 3D analogue of the parabolic peak
    interpolation of image registration, e.g. Q. Tian and M. N. Huhns, "Algorithms for
    subpixel registration", CVGIP 1986).

    Args:
        offsets: (M, 3) the samples' places about the grid's best one, M >= 10 spread in all
            three directions.
        values: (M,) the values there.
        reach: (3,) the box the minimum must lie in, each way along each axis.

    Returns:
        (3,) the minimum's offset, or None when the fit is not a bowl (its Hessian not
        positive definite) or its minimum is outside ``reach``.
    """
    x, y, z = offsets.T
    design = np.stack([np.ones_like(x), x, y, z, x * x, y * y, z * z, x * y, x * z, y * z], 1)
    coef, _, rank, _ = np.linalg.lstsq(design, values, rcond=None)
    if rank < design.shape[1]:
        return None
    g = coef[1:4]
    hessian = np.array([[2 * coef[4], coef[7], coef[8]],
                        [coef[7], 2 * coef[5], coef[9]],
                        [coef[8], coef[9], 2 * coef[6]]])
    if np.any(np.linalg.eigvalsh(hessian) <= 0):
        return None
    best = np.linalg.solve(hessian, -g)
    return best if bool(np.all(np.abs(best) <= reach)) else None
