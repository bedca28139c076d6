"""Operations on a gamma map's grid of cells: normals, smoothing with holes, boxes, subsets.

Helpers of :mod:`radioguide.gamma.gamma_map` and :mod:`radioguide.gamma.hot_spots`; the cells
are a (rows, cols) grid of surface points with NaN where the surface is unknown.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

__all__ = ["evenly", "grid_normals", "smoothed", "smoothed_over", "thinned", "widened"]

_KEPT_SMOOTHINGS = 32  # smoothed boxes kept by smoothed_over's memo (two per hot region)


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
    """A map with unread (NaN) cells smoothed by a Gaussian of the known cells only."""
    known = np.isfinite(v)
    num = ndimage.gaussian_filter(np.where(known, v, 0.0), sigma_cells)
    den = ndimage.gaussian_filter(known.astype(float), sigma_cells)
    return num / np.maximum(den, 1e-9)


def widened(box: tuple[slice, slice], margin: int, shape: tuple[int, ...]
             ) -> tuple[slice, slice]:
    """A box of the grid widened by ``margin`` cells each way (within the grid)."""
    rs, cs = box
    return (slice(max(0, rs.start - margin), min(shape[0], rs.stop + margin)),
            slice(max(0, cs.start - margin), min(shape[1], cs.stop + margin)))


def smoothed_over(v: NDArray[np.float64], sigma_cells: float, labels: NDArray[np.int32],
                   boxes: list[tuple[slice, slice] | None],
                   memo: dict[tuple[object, ...], NDArray[np.float64]] | None = None
                   ) -> NDArray[np.float64]:
    """``smoothed(v)`` on the labelled cells (-inf elsewhere), smoothing only about them.

    Each labelled region's box, widened by the Gaussian's reach, is smoothed on its own: the
    values on the region are those of the whole grid smoothed, at a cost that follows the
    regions' size, not the grid's. With ``memo`` a box whose values are those of a box smoothed
    before (a region no new reading reached) takes that result; at most ``_KEPT_SMOOTHINGS``
    are kept.
    """
    out = np.full(v.shape, -np.inf)
    reach = math.ceil(4.0 * sigma_cells) + 2  # scipy's truncate=4 and a rounding
    for k, box in enumerate(boxes, start=1):
        if box is None:
            continue
        wide = widened(box, reach, v.shape)
        mine = labels[wide] == k
        values = v[wide]
        if memo is None:
            smooth = smoothed(values, sigma_cells)
        else:
            key = (wide[0].start, wide[0].stop, wide[1].start, wide[1].stop, sigma_cells,
                   hash(values.tobytes()))
            smooth = memo.pop(key) if key in memo else smoothed(values, sigma_cells)
            if len(memo) >= _KEPT_SMOOTHINGS:
                memo.pop(next(iter(memo)))
            memo[key] = smooth
        out[wide] = np.where(mine, smooth, out[wide])
    return out


def evenly(indices: NDArray[np.intp], most: int | None) -> NDArray[np.intp]:
    """At most ``most`` of the indices, evenly spread over them (None: all)."""
    if most is None or len(indices) <= most:
        return indices
    return indices[np.round(np.linspace(0, len(indices) - 1, most)).astype(np.intp)]


def thinned(cells: NDArray[np.bool_], most: int) -> NDArray[np.intp]:
    """Flat indices of the cells on the finest sub-grid that keeps at most ``most`` of them.

    The sub-grid holds every s-th row and column; all cells when they are that few.
    """
    rows, cols = np.nonzero(cells)
    if len(rows) <= most:
        return rows * cells.shape[1] + cols
    s = math.ceil(math.sqrt(len(rows) / most))
    keep = (rows % s == 0) & (cols % s == 0)
    while keep.sum() > most:
        s += 1
        keep = (rows % s == 0) & (cols % s == 0)
    if not keep.any():
        keep[len(rows) // 2] = True
    return rows[keep] * cells.shape[1] + cols[keep]
