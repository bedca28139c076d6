"""Hot spots of a gamma map: significant regions, split by peak, each with a fitted source.

The search half of :class:`~radioguide.gamma.gamma_map.GammaMap` (a mixin over its cells and
readings; the map's module docstring gives the method). A hot spot is a connected region of
cells at ``tbr`` times the background or more whose weighted counts are significant against
the background's Poisson expectation (``p < alpha``); a region with two peaks is cut between
them, a region that the hotter spots' fitted sources explain is dropped, and the point source
that best explains the readings near the peak under the count model gives depth and activity.

For sessions of an hour (``bench/long_session.py``) each fit takes a bounded number of
readings and cells, a fit is kept while no new reading reaches its region (and a live one
while few did: :mod:`~radioguide.gamma.warm_starts`), and the grid is smoothed again only
where cells changed. A region's centre is rounded to the millimetre for
the readings near it, so the query goes on incrementally while the centre drifts within that,
and a query about a new centre looks among the readings near it only
(:class:`~radioguide.gamma.reading_log.ReadingLog`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage, special

from radioguide.gamma.grid_ops import SmoothedGrid, smoothed_over, widened
from radioguide.gamma.source_fit import _FIT_READINGS, _PEAK_SEPARATION_MM
from radioguide.gamma.spot_sources import _MARKER_SMOOTH_MM, HotSpot, SpotSources, _Fitted

__all__ = ["HotSpot", "HotSpotSearch"]

# a residual hot spot this close to a first-pass one is what subtracting a misfit source leaves
# (the demo, seed 1: 12.4 mm from a deep source fitted too shallow); sources really found by
# the subtraction pass sat 15.5-18.9 mm from the bright one (tests: 18 mm apart)
_RESIDUAL_EXCLUSION_MM = 14.0
# sessions of at most this many readings (3 minutes at 25 /s) end with the exact analysis: with
# the second pass 0.7-0.9 s warm at 4 500 readings of bench/long_session.py's scan (2 cores)
_EXACT_SESSION_READINGS = 4500

# a map's values as base + scale * slope: (base, slope, scale)
_Parts = tuple[NDArray[np.float64], NDArray[np.float64], float]


class HotSpotSearch(SpotSources):
    """The hot-spot search over a map's cells and readings (mixed into ``GammaMap``).

    The map's attributes are :class:`~radioguide.gamma.source_fit.SourceFit`'s; the search
    keeps its smoothed maps (``_smoothings``) between refreshes, and the found spots' tests
    and refit are :class:`~radioguide.gamma.spot_sources.SpotSources`'.
    """

    _smoothings: dict[float, SmoothedGrid]

    if TYPE_CHECKING:
        def rebuild(self, counts: NDArray[np.float64] | None = None) -> None:
            """Deposit every reading again (``GammaMap.rebuild``)."""

    def _mean_rates(self) -> NDArray[np.float64]:
        """(rows, cols) response-weighted mean of the readings' normalised rates, NaN if unread."""
        out = np.full(self.grid_shape, np.nan)
        c = self.covered
        out[c] = self.weighted_rate[c] / self.weight[c]
        return out

    def values(self) -> NDArray[np.float64]:
        """(rows, cols) normalised rate of each cell (contact-equivalent cps), NaN if unread.

        The response-weighted mean of the readings' normalised rates, with ``prior_weight``
        of the background in it.
        """
        return self._shrunk(self.background())[0]

    def _shrunk(self, bg: float) -> tuple[NDArray[np.float64], _Parts | None]:
        """The cells' mean rates with ``prior_weight`` of ``bg`` in them, and their parts.

        The parts: the values as ``base + bg * slope`` (the smoothings keep them apart, so a
        new ``bg`` smooths nothing again: :class:`~radioguide.gamma.grid_ops.SmoothedGrid`);
        None without a prior.
        """
        if not (self.prior_weight > 0 and math.isfinite(bg)):
            return self._mean_rates(), None
        base, slope = np.full(self.grid_shape, np.nan), np.full(self.grid_shape, np.nan)
        c = self.covered
        inv_den = 1.0 / (self.weight[c] + self.prior_weight)
        base[c] = self.weighted_rate[c] * inv_den
        slope[c] = self.prior_weight * inv_den
        return base + bg * slope, (base, slope, bg)

    def background(self) -> float:
        """The background in the map's units (contact-equivalent cps; NaN when nothing was read).

        With a measured ``background_cps``: that rate over the distance term of each reading's
        sensing distance, median over the readings. Otherwise the median of the cells' mean
        rates over the covered cells.
        """
        if self.background_cps is not None:
            if self._readings.n == 0:
                return math.nan
            # the median over the readings of a rate rising with the distance: that of the
            # middle distances (kept up to date as readings come)
            middle = np.array(self._readings.middle_distances())
            return float(np.mean(self.background_cps / self.model.geometric(middle)))
        v = self._mean_rates()
        ok = np.isfinite(v)
        return float(np.median(v[ok])) if ok.any() else math.nan

    def _split(self, v: NDArray[np.float64], hot: NDArray[np.bool_],
               grids: dict[float, SmoothedGrid] | None = None, parts: _Parts | None = None
               ) -> tuple[NDArray[np.int32], list[int]]:
        """Label the hot cells, one label per peak.

        Peaks are the maxima of the map smoothed over a third of ``_PEAK_SEPARATION_MM``
        (Poisson noise makes many raw ones) at least that far apart; a region holding two is
        cut between them, each cell going to its nearest peak on the surface. A region without
        a peak of its own (beside a brighter one) keeps its highest smoothed cell.

        Args:
            v: (rows, cols) the cells' values, NaN where unread.
            hot: (rows, cols) the hot cells.
            grids: The smoothed maps kept between calls (:func:`grid_ops.smoothed_over`;
                None: smoothed for this call alone).
            parts: ``v`` in parts, for the smoothing (:meth:`_shrunk`; None: ``v`` itself).

        Returns:
            Labels 1..n (0: not hot) and the peak cell (flat index) of each label.
        """
        labels, n = ndimage.label(hot)
        if n == 0:
            return labels.astype(np.int32), []
        r = max(1, int(round(_PEAK_SEPARATION_MM / max(self._spacing_mm(), 1e-6))))
        sigma = max(r / 3.0, 1.0)
        boxes = ndimage.find_objects(labels)
        smooth = smoothed_over(v, sigma, labels, {} if grids is None else grids, parts)
        # a peak's window of 2 r + 1 cells, each region's box widened by r (the smoothed
        # values of every hot cell are in place: the windows see other regions' cells too)
        is_peak = np.zeros_like(hot)
        for k, box in enumerate(boxes, start=1):
            wide = widened(box, r, hot.shape)
            mine = labels[wide] == k
            is_peak[wide] |= mine & (smooth[wide] >= ndimage.maximum_filter(smooth[wide],
                                                                            size=2 * r + 1))
        out = np.zeros(labels.shape, np.int32)
        peaks: list[int] = []
        flat_points = self.points.reshape(-1, 3)
        width = labels.shape[1]
        for k, (rs, cs) in enumerate(boxes, start=1):
            rr, cc = np.nonzero(labels[rs, cs] == k)
            cells = (rr + rs.start) * width + cc + cs.start
            own = cells[is_peak.ravel()[cells]]
            if len(own) == 0:
                own = np.array([int(cells[np.argmax(smooth.ravel()[cells])])])
            if len(own) == 1:
                out.ravel()[cells] = len(peaks) + 1
            else:
                d = np.linalg.norm(flat_points[cells][:, None] - flat_points[own][None],
                                   axis=2)
                out.ravel()[cells] = len(peaks) + 1 + np.argmin(d, axis=1)
            peaks.extend(int(j) for j in own)
        return out, peaks

    def _find(self, bg: float, tbr: float, alpha: float, counts: NDArray[np.float64],
              min_area_mm2: float = 0.0, fit_readings: int | None = None,
              reuse: bool = False, grids: dict[float, SmoothedGrid] | None = None
              ) -> list[_Fitted]:
        """Hot spots of the current accumulation with their sources' amplitudes and cells.

        Regions smaller than ``min_area_mm2`` are left out; ``fit_readings`` bounds each
        source fit and ``reuse`` keeps fits nothing new reached (:meth:`_locate`). ``grids``
        keeps the smoothed maps for the next call (None: the live accumulation's).
        """
        grids = self._smoothings if grids is None else grids
        v, parts = self._shrunk(bg)
        spacing = max(self._spacing_mm(), 1e-6)
        min_cells = min_area_mm2 / spacing ** 2
        hot = np.isfinite(v) & (v >= tbr * bg)
        labels, peaks = self._split(v, hot, grids, parts)
        boxes = ndimage.find_objects(labels)
        marker_map = smoothed_over(v, _MARKER_SMOOTH_MM / spacing, labels, grids, parts)
        spots: list[_Fitted] = []
        flat_points = self.points.reshape(-1, 3)
        width = self.grid_shape[1]
        reach = math.ceil(2.0 * _PEAK_SEPARATION_MM / spacing) + 2  # cells
        for k, peak_cell in enumerate(peaks, start=1):
            box = boxes[k - 1]
            if box is None:
                continue
            # the region's cells in its box (flat indices ascending: as np.nonzero of the grid)
            mine = labels[box] == k
            if mine.sum() < min_cells:
                continue
            observed = float(self.weighted_counts[box][mine].sum())
            expected = bg * float(self.exposure[box][mine].sum())
            # P(X >= observed) for X ~ Poisson(expected): the survival function at one less
            p = (1.0 if observed < 1.0 else
                 float(special.pdtrc(math.floor(observed) - 1, max(expected, 1e-12))))
            if p >= alpha:
                continue
            peak = float(v[box][mine].max())
            # the smoothed map's peak near the region's peak (a wide region reaches towards
            # other sources), and the source fitted about it; looked for in a window of the
            # box about the peak twice as wide as that reach over the cell spacing
            i, j = divmod(peak_cell, width)
            win = (slice(max(box[0].start, i - reach), min(box[0].stop, i + reach + 1)),
                   slice(max(box[1].start, j - reach), min(box[1].stop, j + reach + 1)))
            around = np.linalg.norm(self.points[win] - flat_points[peak_cell], axis=2)
            rr, cc = np.nonzero((labels[win] == k) & (around <= _PEAK_SEPARATION_MM))
            local = (rr + win[0].start) * width + cc + win[1].start
            map_peak = int(local[np.argmax(marker_map.ravel()[local])])
            found = self._locate(map_peak, counts, fit_readings, reuse)
            if found is None:
                continue
            marker, source, above, depth, amp = found
            pos = marker.copy()
            pix = np.asarray(self.camera.project(pos), np.float64).reshape(2)
            spots.append((HotSpot(pos, pix, peak, peak / bg, p, int(mine.sum()), source,
                                  depth), amp, above, map_peak))
        return spots

    def hot_spots(self, tbr: float = 2.0, alpha: float = 1e-3, second_pass: bool = True,
                  fit_readings: int | None = _FIT_READINGS,
                  exact_readings: int = _EXACT_SESSION_READINGS) -> list[HotSpot]:
        """Regions at ``tbr`` times the background or more, significant at ``alpha``.

        With ``second_pass`` the search looks for sources the first pass hid: the fitted
        sources' expected counts are subtracted from every reading, the residual is spread
        again, and hot spots of the residual (against the same background) join the list,
        e.g. a deep source on the shoulder of a bright one that had no peak of its own (a
        residual region must cover at least a disc of half ``_PEAK_SEPARATION_MM`` radius,
        about 113 mm^2: smaller ones are what an imperfect subtraction leaves). It
        spreads every reading once more (about 10 us a reading on a 320 x 180 grid). Every
        spot's source is then fitted again on wider readings, jointly with its neighbours'
        (:meth:`_refitted`).

        Each source fit takes at most ``fit_readings`` of the readings near it and a bounded
        set of candidate cells, so a fit costs the same after an hour as after a minute
        (``bench/long_session.py``); None: every reading and every cell, as exactly as the
        readings allow. The end-of-session analysis (``second_pass``) of a session of at most
        ``exact_readings`` readings is exact whatever ``fit_readings`` is (its budget is
        seconds, not a frame's: the bounded fits' residual spots, weak and broad, may land
        elsewhere or not at all; 0: as ``fit_readings`` says).

        Returns:
            The hot spots, hottest first.
        """
        bg = self.background()
        if not math.isfinite(bg) or bg <= 0:
            return []
        # to four digits: the background moves a little with every reading (its median
        # distance), which would change every cell's value and leave nothing to reuse for
        # the regions that no new reading reached
        bg = float(f"{bg:.4g}")
        counts = self._readings.counts
        if second_pass and len(counts) <= exact_readings:
            fit_readings = None
        first = self._find(bg, tbr, alpha, counts, fit_readings=fit_readings, reuse=True)
        first.sort(key=lambda pair: -pair[0].peak_cps)
        first = self._unexplained(first, counts, bg, tbr, fit_readings)
        found = list(first)
        if first and second_pass:
            t = self._readings.dwell_s
            everyone = self._rows(np.ones(len(counts), bool))
            expected = sum(amp * t * self._kernel(sp.source_mm[None], everyone, top[None])[0]
                           for sp, amp, top, _ in first)
            saved = [a.copy() for a in (self.weight, self.weighted_rate, self.weighted_counts,
                                        self.exposure)]
            residual = np.maximum(counts - expected, 0.0)
            self.rebuild(residual)
            # what a subtraction leaves is noisy at the edges of the sources it removed: a
            # residual hot spot must be as wide as two sources may be close
            second = self._find(bg, tbr, alpha, residual,
                                math.pi * (_PEAK_SEPARATION_MM / 2) ** 2, fit_readings,
                                grids={})
            # nor may it sit on the ring that a misfit source leaves around itself
            second = [fitted for fitted in second
                      if all(np.linalg.norm(fitted[0].position_mm - f.position_mm)
                             > _RESIDUAL_EXCLUSION_MM for f, _, _, _ in first)]
            self.weight, self.weighted_rate, self.weighted_counts, self.exposure = saved
            found = self._refitted(first, second, counts, fit_readings)
        spots = sorted((sp for sp, _, _, _ in found), key=lambda s: -s.peak_cps)
        # two peaks of one broad region, or a source found in both passes: keep the stronger
        kept: list[HotSpot] = []
        for sp in spots:
            if all(np.linalg.norm(sp.position_mm - k.position_mm) > _PEAK_SEPARATION_MM
                   for k in kept):
                kept.append(sp)
        return kept
