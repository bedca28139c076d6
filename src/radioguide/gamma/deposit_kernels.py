"""Numba kernel that spreads readings over a gamma map's cells (internal).

A reading reaches the cells inside its footprint, the cone of half the FWHM about the probe's
axis, with the weight ``R(theta)^k`` (:class:`~radioguide.gamma.gamma_map.GammaMap`). The
footprint is found as ``GammaMap`` always found it, on every ``coarse``-th cell first and then
cell by cell in the box around it (two coarse cells wider each way), but the coarse search
looks only in a window about the cell the axis hit (the whole grid when the footprint reaches
the window's edge, or the hit is off the grid), and the weight is read from a table of
``R(arccos c)^k`` over the cosine ``c`` (linear interpolation on 8 192 intervals: relative
error below 1e-8). Each also adds to the coverage layer what a source below each cell of its
footprint would have given it (the count model's distance term and angular response, read from
a second table). So a reading costs its box, about 2 700 cells on the long-session bench's
plane, not the whole coarse grid and an ``arccos`` per cell: an hour's 90 000 readings are
spread again in about a second (``bench/long_session.py``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__: list[str] = []  # internal module

TABLE_INTERVALS = 8192  # the weight table: R(arccos c)^k at linspace(cos_half, 1, this + 1)


@nb.njit(cache=True, inline="always")
def _cos_within(points, i, j, tx, ty, tz, ax, ay, az, cos_half):
    """Cosine of the angle between the axis and the tip-to-cell vector, or -2 outside the cone.

    -2 too for an unknown cell. For a cone narrower than a half-space (``cos_half > 0``) the
    test ``c >= cos_half`` is made on squares (``v.a > 0`` and ``(v.a)^2 >= cos_half^2 |v|^2``)
    so that a cell outside costs neither a square root nor a division: most of a footprint's
    box is outside.
    """
    px = points[i, j, 0]
    if px != px:
        return -2.0
    vx = px - tx
    vy = points[i, j, 1] - ty
    vz = points[i, j, 2] - tz
    along = vx * ax + vy * ay + vz * az
    d2 = vx * vx + vy * vy + vz * vz
    if cos_half > 0.0 and (along <= 0.0 or along * along < cos_half * cos_half * d2):
        return -2.0
    c = along / max(math.sqrt(d2), 1e-9)
    return c if c >= cos_half else -2.0


@nb.njit(cache=True)
def _coarse_extent(points, coarse, r0, r1, c0, c1, tx, ty, tz, ax, ay, az, cos_half):
    """Coarse rows and columns (first, last) of coarse cells inside the cone in a window.

    The window is coarse rows ``r0..r1`` and columns ``c0..c1`` (inclusive); (-1, -1, -1, -1)
    when none is inside.
    """
    rmin, rmax, cmin, cmax = -1, -1, -1, -1
    for ci in range(r0, r1 + 1):
        for cj in range(c0, c1 + 1):
            if _cos_within(points, ci * coarse, cj * coarse, tx, ty, tz, ax, ay, az,
                           cos_half) >= cos_half:
                if rmin < 0 or ci < rmin:
                    rmin = ci
                if ci > rmax:
                    rmax = ci
                if cmin < 0 or cj < cmin:
                    cmin = cj
                if cj > cmax:
                    cmax = cj
    return rmin, rmax, cmin, cmax


@nb.njit(cache=True, inline="always")
def _lookup(table, lo, c):
    """Linear interpolation of a table over cosines ``linspace(lo, 1)`` at cosine ``c``."""
    x = (c - lo) * (TABLE_INTERVALS / (1.0 - lo))
    k = int(x)
    if k >= TABLE_INTERVALS:
        return table[TABLE_INTERVALS]
    return table[k] + (x - k) * (table[k + 1] - table[k])


@nb.njit(cache=True, nogil=True)  # nogil: a long rebuild is spread over threads
def deposit(points, normals, weight, weighted_rate, weighted_counts, exposure, sensitivity,
            intrinsics, step, coarse, window_cells, cos_half, table, coverage, response,
            tips, axes, hits, values, counts_only):
    """Spread readings over the cells; returns which readings reached any cell.

    Args:
        points: (rows, cols, 3) cells' surface points, mm (NaN: unknown).
        weight: (rows, cols) accumulated weight, added to (as the three below).
        weighted_rate: (rows, cols) accumulated weighted normalised rates.
        weighted_counts: (rows, cols) accumulated weighted counts.
        exposure: (rows, cols) accumulated weighted dwell times the distance term, s.
        sensitivity: (rows, cols) accumulated dwell times the count model's distance term
            and angular response for a source ``coverage[0]`` mm below the cell along its
            inward normal, s (the coverage layer).
        normals: (rows, cols, 3) cells' outward unit normals.
        intrinsics: (4,) fx, fy, cx, cy of the reference camera, px.
        step: Cell spacing, px.
        coarse: The coarse search's stride, cells.
        window_cells: (n,) half-width of each reading's coarse search window, cells.
        cos_half: Cosine of half the FWHM (the footprint's edge).
        table: (TABLE_INTERVALS + 1,) weight at cosines ``linspace(cos_half, 1)``.
        coverage: (3,) the coverage source's depth, mm, the count model's ``d0``, mm, and
            the cosine of the widest angle the response table holds.
        response: (TABLE_INTERVALS + 1,) the angular response at cosines
            ``linspace(coverage[2], 1)``.
        tips: (n, 3) probe tips, reference frame, mm.
        axes: (n, 3) unit probe axes.
        hits: (n, 3) sensing points, mm.
        values: (n, 4) what each reading adds per unit weight: normalised rate, counts and
            dwell times the distance term; and its dwell, s.
        counts_only: Add to ``weighted_rate`` and ``weighted_counts`` alone (the others
            depend only on where the readings and cells are: spreading other counts of the
            same readings on the same cells leaves them as they are).

    Returns:
        (n,) bool.
    """
    rows, cols = weight.shape
    crows = (rows - 1) // coarse + 1
    ccols = (cols - 1) // coarse + 1
    depth, d0, cos_wide = coverage[0], coverage[1], coverage[2]
    touched = np.zeros(len(tips), np.bool_)
    for r in range(len(tips)):
        tx, ty, tz = tips[r, 0], tips[r, 1], tips[r, 2]
        ax, ay, az = axes[r, 0], axes[r, 1], axes[r, 2]
        hz = hits[r, 2]
        full = True
        rmin = -1
        if hz > 0:
            u = intrinsics[0] * hits[r, 0] / hz + intrinsics[2]
            v = intrinsics[1] * hits[r, 1] / hz + intrinsics[3]
            i0 = int(round((v - step // 2) / step))
            j0 = int(round((u - step // 2) / step))
            if 0 <= i0 < rows and 0 <= j0 < cols:
                m = window_cells[r] // coarse + 1
                ci, cj = i0 // coarse, j0 // coarse
                r0, r1 = max(0, ci - m), min(crows - 1, ci + m)
                c0, c1 = max(0, cj - m), min(ccols - 1, cj + m)
                rmin, rmax, cmin, cmax = _coarse_extent(points, coarse, r0, r1, c0, c1,
                                                        tx, ty, tz, ax, ay, az, cos_half)
                # a footprint that reaches the window's edge inside the grid may go on
                full = rmin < 0 or ((rmin == r0 and r0 > 0) or (rmax == r1 and r1 < crows - 1)
                                    or (cmin == c0 and c0 > 0)
                                    or (cmax == c1 and c1 < ccols - 1))
        if full:
            rmin, rmax, cmin, cmax = _coarse_extent(points, coarse, 0, crows - 1, 0, ccols - 1,
                                                    tx, ty, tz, ax, ay, az, cos_half)
        if rmin >= 0:
            row0, row1 = max(0, (rmin - 2) * coarse), min(rows, (rmax + 3) * coarse)
            col0, col1 = max(0, (cmin - 2) * coarse), min(cols, (cmax + 3) * coarse)
        else:  # too small for the coarse cells: the whole grid
            row0, row1, col0, col1 = 0, rows, 0, cols
        rate, counts, expo, dwell = values[r, 0], values[r, 1], values[r, 2], values[r, 3]
        for i in range(row0, row1):
            for j in range(col0, col1):
                c = _cos_within(points, i, j, tx, ty, tz, ax, ay, az, cos_half)
                if c < cos_half:
                    continue
                w = _lookup(table, cos_half, c)
                if w > 0.0:
                    touched[r] = True
                    weighted_rate[i, j] += w * rate
                    weighted_counts[i, j] += w * counts
                    if counts_only:
                        continue
                    weight[i, j] += w
                    exposure[i, j] += w * expo
                elif counts_only:
                    continue
                # a source ``depth`` below the cell, as the count model sees it
                sx = points[i, j, 0] - depth * normals[i, j, 0] - tx
                sy = points[i, j, 1] - depth * normals[i, j, 1] - ty
                sz = points[i, j, 2] - depth * normals[i, j, 2] - tz
                ds = math.sqrt(sx * sx + sy * sy + sz * sz)
                cs = (sx * ax + sy * ay + sz * az) / max(ds, 1e-9)
                if cs >= cos_wide:
                    sensitivity[i, j] += (dwell * d0 * d0 / ((ds + d0) * (ds + d0))
                                          * _lookup(response, cos_wide, cs))
    return touched
