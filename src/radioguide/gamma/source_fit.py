"""The point-source fit under a hot spot: candidates, likelihood, the place and the marker.

The fitting half of :class:`~radioguide.gamma.hot_spots.HotSpotSearch` (a mixin over the map's
cells and readings): for a map's peak, point sources at ``_DEPTHS_MM`` under every covered cell
near it are fitted to the readings that sensed there (``counts ~ dwell (B + A K)``, the kernel
and least squares of :mod:`~radioguide.gamma.source_kernel`), and the likelihood over cells and
depths gives the source's place, fused with the peak's. A fit takes a bounded number of
readings and cells however long the session, and is kept while no new reading reaches its
region (a live refresh's, while few did: :mod:`~radioguide.gamma.warm_starts`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from radioguide.gamma.grid_ops import evenly, quadratic_minimum, thinned
from radioguide.gamma.source_kernel import _DEPTHS_MM, Others, SourceKernel
from radioguide.gamma.warm_starts import WarmStarts
from radioguide.geometry.camera import PinholeCamera

__all__ = ["SourceFit"]

_PEAK_SEPARATION_MM = 12.0  # peaks closer than this are one hot spot
_MIN_READINGS = 8  # readings that must have sensed a hot spot's neighbourhood
# readings that sensed this near the map's peak take part in its fit. Wider tells more on a
# short scan of one source (twelve 4 s site scans, true surface and poses: the least-squares
# place within 12 mm was median 1.66, max 5.11 mm off; within 20 mm, median 1.35, max 2.67),
# but with 20 mm a bright source's fit took in a weak one's readings 18 mm away, and the
# subtraction pass no longer found it
_SENSED_WITHIN_MM = 12.0
# ...and the end-of-session analysis's refit those within this, jointly with the other hot
# spots' sources (HotSpotSearch._refitted; the live fit has no second pass's spots to fit
# with, and keeps 12 mm)
_WIDE_SENSED_MM = 20.0
_FIT_RADIUS_MM = 15.0  # a source is fitted below the covered cells this near the map's peak
_LIKELY = 1e-3  # a sub-grid's cells this likely (of the best) are refitted cell by cell
_BAND_READINGS = 800  # readings in that refit, at most
_REFINE_READINGS = 2000  # readings in the fit between the cells (_refined), at most
_REFINE_MOVES = 3  # times that fit moves to a neighbouring cell or depth, at most
# the map's peak's uncertainty each way, fused with the fit's place (_locate); with 2 mm the
# sources within 5 mm on bench/hot_spots.py's scans were as many as with the peak alone, and
# more where the sources lie anywhere under the sweep (docs/ar.md)
_MAP_PEAK_SD_MM = 2.0
# a hot spot's point-source fit, bounded: readings that take part and candidate cells
_FIT_READINGS = 400
_FIT_CELLS = 200
_CENTRE_GRID_MM = 1.0  # a region's centre is rounded to this for the readings near it
_KEPT_FITS = 64  # fits kept for regions that nothing new reached (GammaMap._locate)
# a sharp fit's place starts the next fit about a map's peak this near (half the peaks' least
# separation: another hot spot's peak is further)
_WARM_MM = 0.5 * _PEAK_SEPARATION_MM
# ...and it is checked on the sub-grid again once the readings near the peak grew by this share
_RECHECK_GROWTH = 0.05
# a live refresh's fit about a map's peak stands for the next while the readings near the peak
# grew by less than this share and the peak stayed within _REFIT_WITHIN_MM (WarmStarts.fresh)
_REFIT_GROWTH = 0.05
_REFIT_WITHIN_MM = 1.0


class SourceFit(SourceKernel):
    """The source fit over a map's cells and readings (mixed into ``GammaMap``).

    Attributes (with :class:`~radioguide.gamma.source_kernel.SourceKernel`'s):
        pixels: (rows, cols, 2) the cells' reference-image pixels.
        known: (rows, cols) cells on the surface.
        weight: (rows, cols) response weight the readings gave each cell.
        weighted_rate: (rows, cols) their normalised rates, weighted.
        weighted_counts: (rows, cols) their counts, weighted.
        exposure: (rows, cols) their weighted dwell times the distance term, s.
        camera: The reference camera.
        step: Cell spacing, reference pixels.
        grid_shape: (rows, cols).
        prior_weight: Weight of the background prior in each cell's mean.
        background_cps: A measured background rate, cps (None: estimated from the map).
    """

    pixels: NDArray[np.float64]
    known: NDArray[np.bool_]
    weight: NDArray[np.float64]
    weighted_rate: NDArray[np.float64]
    weighted_counts: NDArray[np.float64]
    exposure: NDArray[np.float64]
    camera: PinholeCamera
    step: int
    grid_shape: tuple[int, ...]
    prior_weight: float
    background_cps: float | None
    sharpness: float
    _spacing: float | None
    _warm: WarmStarts
    _fits: dict[tuple[int, int, int | None, float],
                tuple[NDArray[np.float64], NDArray[np.float64],
                      NDArray[np.float64], float, float]]

    def _locate(self, map_peak: int, counts: NDArray[np.float64],
                fit_readings: int | None = None, reuse: bool = False,
                sensed_mm: float | None = None, others: Others | None = None
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                           float, float] | None:
        """The point source that best explains the readings near a map's peak, and the marker.

        Args:
            map_peak: The smoothed map's peak (flat index); the candidates are the covered
                cells within ``_FIT_RADIUS_MM`` of it.
            counts: Every reading's counts.
            fit_readings: At most this many readings take part (None: all).
            reuse: Keep a fit until its cells or readings change.
            sensed_mm: The readings that sensed this near the map's peak take part (None:
                ``_SENSED_WITHIN_MM``).
            others: Other sources fitted at the same time, at fixed places (each with a
                free amplitude: :meth:`SourceKernel._least_squares`).

        Returns:
            The marker (3,), the source (3,), the surface point above it (3,), its depth (mm)
            and its amplitude (cps at unit kernel): the likelihood's means; None when fewer
            than ``_MIN_READINGS`` readings sensed the neighbourhood.

        For each candidate the count model's kernel ``K = d0^2/(d+d0)^2 R(theta)`` over the
        readings gives ``counts ~ dwell (B + A K)``; ``A`` and the background ``B`` are fitted
        by least squares. Candidates lie below each cell at ``_DEPTHS_MM`` along the tissue's
        inward normal, with a uniform prior over cells and depths; the likelihood is
        ``exp(-(SSE - SSE_min) / 2 s^2)``, ``s^2`` the best fit's residual variance (on a
        subset of the readings, the SSE's rise scaled by all of them over the subset). Its mean
        and covariance over the cells are fused (a product of Gaussians) with the map's peak,
        taken as ``_MAP_PEAK_SD_MM`` uncertain each way: where the probe kept one lean the
        fit cannot tell a deep source from a shallow one further along the lean (its
        covariance is long that way) and the map's peak decides along that line, while
        across it, and wherever the probe looked from several directions, the fit decides:
        a scan that passed the source once or twice (a short one) leaves the map's peak on
        its path, not over the source. The marker is the fused point on the tangent plane
        of the cell nearest it (not that cell: a point half-way between two cells would move
        a whole cell with the readings' last digit); the source is the likelihood's mean,
        its amplitude fitted again there. A likelihood sharper than the grid (its best
        candidate holding more than half of it) is placed between the cells and depths
        instead (:meth:`_refined`, with up to ``_REFINE_READINGS`` readings), and its spread
        is the cells' own. Only readings that sensed the candidates'
        neighbourhood (sensing point within ``sensed_mm`` of their centre) take
        part, so another source elsewhere does not pull the fit.

        With ``fit_readings`` the cost is bounded however long the session: at most that many
        of those readings take part (evenly spread over the session), and the candidates are
        the cells on a sub-grid of at most ``_FIT_CELLS``. The cells where that fit is likely
        (:meth:`_band`) are then fitted one by one: with up to ``_BAND_READINGS`` readings when
        there were more than ``fit_readings``, else with the same readings, the sub-grid's
        other cells standing for the tails. With ``reuse`` (the measured counts) a fit is kept
        until its cells or the readings near it change: a search after readings elsewhere
        (the surgeon at another site) refits only where they landed. A bounded fit also
        stands for the next while the readings near its peak grew by less than
        ``_REFIT_GROWTH`` and the peak moved less than ``_REFIT_WITHIN_MM``
        (:meth:`~radioguide.gamma.warm_starts.WarmStarts.fresh`; its marker fused again).
        """
        t_all = self._readings.dwell_s
        width = self.grid_shape[1]
        points = self.points.reshape(-1, 3)
        # the centre to the millimetre: as the peak moves, each new centre would start an
        # incremental query again (over the readings near it: ReadingLog)
        centre = np.round(points[map_peak] / _CENTRE_GRID_MM)
        sensed_mm = _SENSED_WITHIN_MM if sensed_mm is None else sensed_mm
        near = self._readings.sensed_within(centre * _CENTRE_GRID_MM, sensed_mm)
        if len(near) < _MIN_READINGS:
            return None  # too few readings sensed it: not a hot spot to trust
        # the same peak and readings: the same fit
        key = (map_peak, len(near), fit_readings, sensed_mm)
        if reuse and key in self._fits:
            return self._fits[key]
        region = self._covered_near(map_peak, _FIT_RADIUS_MM)
        kept = self._warm.near(points[map_peak]) if reuse and fit_readings is not None else None
        if kept is not None and self._warm.fresh(kept, points[map_peak], len(near)):
            mean, cov, source, depth, amp = kept.fit  # a few new readings: the kept fit's
            return self._kept_fit(key, (self._marker(map_peak, region, mean, cov), source,
                                        mean, depth, amp))
        flat, step = (region, 1) if fit_readings is None else thinned(region, width,
                                                                      _FIT_CELLS)
        near_all = near
        warm = (self._from_warm(points[map_peak], flat, step, near_all, counts, fit_readings)
                if reuse else None)
        refined, checked = warm if warm is not None else (None, len(near_all))
        if refined is not None:
            near = evenly(near_all, _BAND_READINGS)  # the amplitude's, as the band's
            c, t = counts[near], t_all[near]
        else:
            near = evenly(near_all, fit_readings)
            c, t = counts[near], t_all[near]
            sse, _ = self._fit(flat, near, c, t, others=others)
            area = np.ones(len(flat))  # the cells each candidate stands for
            if len(near) < len(near_all):
                # a likelihood sharper than these readings tell: every cell where it is high,
                # with up to _BAND_READINGS readings (the tails' share is then negligible)
                flat, _, _ = self._band(region, flat, step, sse, len(c))
                near = evenly(near_all, _BAND_READINGS)
                c, t = counts[near], t_all[near]
                sse, _ = self._fit(flat, near, c, t, others=others)
                area = np.ones(len(flat))
            elif step > 1:
                # a likelihood sharper than the sub-grid: every cell where it is high, and the
                # sub-grid's others for the tails (each standing for step^2 cells)
                band, band_step, likely = self._band(region, flat, step, sse, len(c))
                fine = np.setdiff1d(band, flat, assume_unique=True)
                fine_sse, _ = self._fit(fine, near, c, t, others=others)
                # a band thinned to _FIT_CELLS stands for all its cells, and the sub-grid's
                # cells among those that it left out for none (else they would count twice)
                cell_area = float(band_step * band_step)
                area = np.where(np.isin(flat, band), cell_area,
                                np.where(np.isin(flat, likely), 0.0, float(step * step)))
                flat = np.concatenate([flat, fine])
                sse = np.concatenate([sse, fine_sse], axis=1)
                area = np.concatenate([area, np.full(len(fine), cell_area)])
            least = float(sse.min())
            var = max(least / max(len(c) - 3, 1), 1e-12)
            # the readings that took part stand for all that sensed there: their SSE's rise
            # is that share of all the readings' (else a subset's broader likelihood would
            # let the map's peak pull the fused place further than all the readings would)
            share = len(near_all) / len(near)
            joint = area * np.exp(-(sse - least) * share / (2.0 * var))  # (D, C)
            joint /= joint.sum()
            best = np.unravel_index(int(np.argmax(joint)), joint.shape)
            # sharper than the grid: the place between its cells and depths
            if joint[best] > 0.5:  # with up to _REFINE_READINGS readings (a few sources' fit)
                sharp = evenly(near_all, None if fit_readings is None else _REFINE_READINGS)
                refined = self._refined(int(flat[best[1]]), int(best[0]), sharp,
                                        counts[sharp], t_all[sharp], others)
        # the cells' own spacing as the least spread: a sharp likelihood is one cell wide
        floor = (self._spacing_mm() ** 2 / 12.0) * np.eye(3)
        place = None
        if refined is None:
            w = joint.sum(axis=0)  # per cell, over its depths
            cand = points[flat]
            mean = w @ cand
            off = cand - mean
            cov = (w[:, None] * off).T @ off + floor
            # the source: the likelihood's mean, below the fit's mean surface point
            depths = np.asarray(_DEPTHS_MM)
            depth = float(joint.sum(axis=1) @ depths)
            source = mean + (depths @ joint) @ (-self.normals.reshape(-1, 3)[flat])
        else:
            source, mean, depth, place = refined
            cov = floor
        rows = self._rows(near)
        _, amps = self._least_squares(self._kernel(source[None], rows, mean[None]), c, t,
                                      self._fixed(others, rows, t))
        amp = float(amps[0])
        if reuse and fit_readings is not None:  # (an exact fit starts no bounded one)
            self._warm.keep(points[map_peak], place, checked, (mean, cov, source, depth, amp),
                            len(near_all))
        return self._kept_fit(key, (self._marker(map_peak, region, mean, cov), source, mean,
                                    depth, amp), reuse)

    def _marker(self, map_peak: int, region: NDArray[np.intp], mean: NDArray[np.float64],
                cov: NDArray[np.float64]) -> NDArray[np.float64]:
        """A fit's place (mean (3,), covariance (3, 3)) fused with the map's peak, on the surface.

        The product of Gaussians with the peak taken as ``_MAP_PEAK_SD_MM`` uncertain each way,
        put on the tangent plane of the region's cell nearest it (:meth:`_locate`).
        """
        points = self.points.reshape(-1, 3)
        peak_info = np.eye(3) / _MAP_PEAK_SD_MM ** 2
        fit_info = np.linalg.inv(cov)
        fused = np.linalg.solve(fit_info + peak_info, fit_info @ mean
                                + peak_info @ points[map_peak])
        cell = int(region[np.argmin(np.linalg.norm(points[region] - fused, axis=1))])
        normal = self.normals.reshape(-1, 3)[cell]
        return fused - float((fused - points[cell]) @ normal) * normal

    def _kept_fit(self, key: tuple[int, int, int | None, float],
                  fit: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                             float, float], keep: bool = True
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                             float, float]:
        """``fit``, kept for the same peak and readings when ``keep``."""
        if keep:
            if len(self._fits) >= _KEPT_FITS:
                self._fits.pop(next(iter(self._fits)))
            self._fits[key] = fit
        return fit

    @property
    def covered(self) -> NDArray[np.bool_]:
        """Cells that readings have reached with a useful weight."""
        return self.weight >= 0.25

    def _band(self, region: NDArray[np.intp], flat: NDArray[np.intp], step: int,
              sse: NDArray[np.float64], n_readings: int
              ) -> tuple[NDArray[np.intp], int, NDArray[np.intp]]:
        """The region's cells where a sub-grid's fit (:meth:`_locate`) is likely.

        Every cell within ``step - 1`` rows and columns of a sub-grid cell whose likelihood is
        at least ``_LIKELY`` of the best (at most ``_FIT_CELLS``, thinned again if more).

        Args:
            region: The candidates (flat indices, ascending).
            flat: The sub-grid's cells of them.
            step: The sub-grid's step.
            sse: (D, len(flat)) the sub-grid's SSE per depth.
            n_readings: Readings in that fit.

        Returns:
            The band's cells (thinned), the step of its thinning (1: all its cells) and all
            its cells.
        """
        width = self.grid_shape[1]
        least = float(sse.min())
        var = max(least / max(n_readings - 3, 1), 1e-12)
        likely = np.exp(-(sse.min(axis=0) - least) / (2.0 * var)) >= _LIKELY
        rows, cols = np.divmod(region, width)
        r0, c0 = int(rows.min()), int(cols.min())
        seed = np.zeros((int(rows.max()) - r0 + 1, int(cols.max()) - c0 + 1), bool)
        fr, fc = np.divmod(flat[likely], width)
        seed[fr - r0, fc - c0] = True
        if step > 1:
            seed = ndimage.binary_dilation(seed, np.ones((2 * step - 1, 2 * step - 1), bool))
        whole = region[seed[rows - r0, cols - c0]]
        band, band_step = thinned(whole, width, _FIT_CELLS)
        return band, band_step, whole

    def _refined(self, cell: int, depth_index: int, near: NDArray[np.intp],
                 c: NDArray[np.float64], t: NDArray[np.float64], others: Others | None = None
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], float,
                            tuple[int, int]] | None:
        """The source between the grid's cells and depths, where its likelihood is sharper.

        With thousands of readings the likelihood is narrower than a cell (0.6 mm at 150 mm)
        and a depth step: its mean is then its best candidate, and the place moves a cell at
        a time. The SSE's quadratic fitted over the best candidate's neighbours (the 3 x 3
        cells about its cell, at its depth and the depths either side, fitted to the readings
        given) places the source between them (:func:`grid_ops.quadratic_minimum`).

        Args:
            cell: The best candidate's cell (flat index).
            depth_index: Its depth (index into ``_DEPTHS_MM``).
            near: The readings of the fit (indices).
            c: (R,) their counts.
            t: (R,) their dwell times, s.
            others: Other sources fitted at the same time (:meth:`_locate`).

        Returns:
            The source (3,), the surface point above it (3,), its depth (mm) and the
            candidate it was placed about (cell, depth index: a start for the next); None where
            the best is at the shallowest or deepest depth or beside an unread cell, or the
            SSE is not a bowl there, or its minimum stays more than a cell or a depth step
            away after ``_REFINE_MOVES`` moves to the candidate nearest it.
        """
        depths = np.asarray(_DEPTHS_MM)
        h, w = self.grid_shape
        for _ in range(_REFINE_MOVES + 1):
            i, j = divmod(cell, w)
            if not (0 < depth_index < len(depths) - 1 and 0 < i < h - 1 and 0 < j < w - 1):
                return None
            around = (np.arange(i - 1, i + 2)[:, None] * w
                      + np.arange(j - 1, j + 2)[None]).ravel()
            if not self.covered.ravel()[around].all():
                return None
            points = self.points.reshape(-1, 3)[around]
            inward = -self.normals.reshape(-1, 3)[around]
            levels = np.arange(depth_index - 1, depth_index + 2)
            sse = self._fit(around, near, c, t, tuple(depths[levels]), others)[0]  # (3, 9)
            n = inward[4]  # the middle cell's
            u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
            u /= np.linalg.norm(u)
            frame = np.stack([u, np.cross(n, u), n])  # two tangents and the inward normal
            sources = points[None] + depths[levels][:, None, None] * inward[None]
            base = points[4] + depths[depth_index] * n
            spacing = float(np.linalg.norm(points[[3, 1]] - points[4], axis=1).max())
            step = float(depths[depth_index + 1] - depths[depth_index])
            found = quadratic_minimum((sources.reshape(-1, 3) - base) @ frame.T,
                                      sse.reshape(-1), np.array([2 * spacing, 2 * spacing,
                                                                 1.5 * step]))
            if found is None:
                return None
            on_surface = points[4] + found[:2] @ frame[:2]
            if float(np.linalg.norm(found[:2])) <= spacing and abs(found[2]) <= step:
                return (base + found @ frame, on_surface, float(depths[depth_index] + found[2]),
                        (cell, depth_index))
            # beyond the neighbours about this cell or depth (the grid's best beside the
            # likelihood's): the fit again about the candidate nearest the minimum
            nearest = int(np.argmin(np.linalg.norm(points - on_surface, axis=1)))
            cell, depth_index = int(around[nearest]), depth_index + int(round(found[2] / step))
        return None

    def _from_warm(self, peak: NDArray[np.float64], flat: NDArray[np.intp], step: int,
                   near: NDArray[np.intp], counts: NDArray[np.float64],
                   fit_readings: int | None
                   ) -> tuple[tuple[NDArray[np.float64], NDArray[np.float64], float,
                                    tuple[int, int]], int] | None:
        """The fit between the cells from where the last one about this peak was placed.

        A bounded fit (:meth:`_locate` with ``fit_readings``, a sub-grid or a subset) whose
        peak kept a place (:class:`~radioguide.gamma.warm_starts.WarmStarts`) checks it on the
        sub-grid with half the readings, once the readings have grown by ``_RECHECK_GROWTH``
        since the last check: where that fit's best is within a step of the place,
        :meth:`_refined` starts there (the band's fit about that best would find the same
        candidate). Readings only add up, so a likelihood once sharper than the grid stays
        so; near that edge a fit from a kept place is placed between the cells where a fit
        from nothing would take the likelihood's mean (1500 readings over one source: 0.4 mm
        apart), and it does not flip between the two from one refresh to the next.

        Args:
            peak: The map's peak (3,), mm.
            flat: The sub-grid's cells (flat indices) and...
            step: ...its step.
            near: The readings (indices) that sensed the peak's neighbourhood.
            counts: (N,) every reading's counts.
            fit_readings: The fit's bound on its readings (None: unbounded, no warm start).

        Returns:
            As :meth:`_refined`, and the readings at the place's last check; None where no
            place is kept, the fit is not bounded, the place is not beside the check's best,
            or the fit from it fails.
        """
        kept = self._warm.near(peak)
        if (kept is None or kept.place is None or fit_readings is None
                or (len(near) <= fit_readings and step == 1)):
            return None
        t_all = self._readings.dwell_s
        checked = kept.checked_readings
        if self._warm.due(kept, len(near)):
            check = evenly(near, max(fit_readings // 2, 1))
            sse, _ = self._fit(flat, check, counts[check], t_all[check])
            best = int(flat[int(np.argmin(sse.min(axis=0)))])
            if not WarmStarts.beside(kept.place, best, step, self.grid_shape[1]):
                return None
            checked = len(near)
        sharp = evenly(near, _REFINE_READINGS)
        refined = self._refined(*kept.place, sharp, counts[sharp], t_all[sharp])
        return None if refined is None else (refined, checked)

    def _covered_near(self, cell: int, radius_mm: float) -> NDArray[np.intp]:
        """Flat indices (ascending) of the covered cells within ``radius_mm`` of a cell.

        Looked for in a window of the grid about the cell (twice as wide as the radius over
        the median cell spacing: the surface is smooth at that scale).
        """
        h, w = self.grid_shape
        i, j = divmod(int(cell), w)
        m = math.ceil(2.0 * radius_mm / max(self._spacing_mm(), 1e-6)) + 2
        box = (slice(max(0, i - m), min(h, i + m + 1)), slice(max(0, j - m), min(w, j + m + 1)))
        with np.errstate(invalid="ignore"):
            near = self.covered[box] & (np.linalg.norm(
                self.points[box] - self.points.reshape(-1, 3)[cell], axis=2) <= radius_mm)
        rr, cc = np.nonzero(near)
        return ((rr + box[0].start) * w + cc + box[1].start).astype(np.intp)

    def _spacing_mm(self) -> float:
        """Median distance between neighbouring cells, mm (kept until the cells move)."""
        if self._spacing is None:
            pts = self.points
            self._spacing = float(np.nanmedian(np.linalg.norm(pts[:, 1:] - pts[:, :-1],
                                                              axis=2)))
        return self._spacing
