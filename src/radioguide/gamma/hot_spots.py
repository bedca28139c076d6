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
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage, special

from radioguide.gamma.grid_ops import SmoothedGrid, evenly, smoothed_over, widened
from radioguide.gamma.source_fit import (
    _CENTRE_GRID_MM,
    _FIT_READINGS,
    _KEPT_FITS,
    _PEAK_SEPARATION_MM,
    SourceFit,
)

__all__ = ["HotSpot", "HotSpotSearch"]

# a residual hot spot this close to a first-pass one is what subtracting a misfit source leaves
# (the demo, seed 1: 12.4 mm from a deep source fitted too shallow); sources really found by
# the subtraction pass sat 15.5-18.9 mm from the bright one (tests: 18 mm apart)
_RESIDUAL_EXCLUSION_MM = 14.0
_MARKER_SMOOTH_MM = 2.5  # the map's peak is that of the map smoothed this much
# sessions of at most this many readings (3 minutes at 25 /s) end with the exact analysis: with
# the second pass 0.7-0.9 s warm at 4 500 readings of bench/long_session.py's scan (2 cores)
_EXACT_SESSION_READINGS = 4500


@dataclass(frozen=True)
class HotSpot:
    """A region of high activity on the tissue.

    Attributes:
        position_mm: (3,) the marker: the map's peak fused with the source fit's place
            (``SourceFit._locate``), a surface point in the reference camera frame.
        pixel: (2,) its reference-image pixel.
        peak_cps: Highest normalised rate in the region (contact-equivalent cps).
        tbr: Peak over background.
        p_value: Poisson probability of the region's counts under the background alone.
        n_cells: Cells in the region.
        source_mm: (3,) the point source that best fits the readings near the marker (below
            a surface cell, along the tissue's inward normal), reference camera frame.
        depth_mm: Its depth below the surface, mm (the fit's mean over 0, 4, 8 and 12).
    """

    position_mm: NDArray[np.float64]
    pixel: NDArray[np.float64]
    peak_cps: float
    tbr: float
    p_value: float
    n_cells: int
    source_mm: NDArray[np.float64]
    depth_mm: float

    def to_json(self) -> dict[str, object]:
        """Its fields for a JSON file (frames.jsonl, summary.json)."""
        return {"position_mm": self.position_mm, "pixel": self.pixel, "tbr": self.tbr,
                "peak_cps": self.peak_cps, "p_value": self.p_value,
                "source_mm": self.source_mm, "depth_mm": self.depth_mm}


# a hot spot, its source's fitted amplitude and the surface point straight above the source
_Fitted = tuple[HotSpot, float, NDArray[np.float64]]
# a map's values as base + scale * slope: (base, slope, scale)
_Parts = tuple[NDArray[np.float64], NDArray[np.float64], float]


class HotSpotSearch(SourceFit):
    """The hot-spot search over a map's cells and readings (mixed into ``GammaMap``).

    The map's attributes are :class:`~radioguide.gamma.source_fit.SourceFit`'s; the search
    keeps its smoothed maps (``_smoothings``) and the explained test's gains (``_gains``) and
    verdicts (``_verdicts``, on the measured counts) between refreshes.
    """

    _smoothings: dict[float, SmoothedGrid]
    _gains: dict[tuple[bytes, int, int], tuple[NDArray[np.float64], float] | None]
    _verdicts: dict[tuple[object, ...], bool]

    if TYPE_CHECKING:
        def rebuild(self, counts: NDArray[np.float64] | None = None) -> None:
            """Deposit every reading again (``GammaMap.rebuild``)."""

    def _footprint_weights(self, points: NDArray[np.float64], tips: NDArray[np.float64],
                           axes: NDArray[np.float64]) -> NDArray[np.float64]:
        """(R, C) weights with which R readings (tips, unit axes (R, 3)) reach C points (C, 3).

        The angular response raised to ``sharpness``, zero beyond half the FWHM (the footprint).
        """
        # |p - t|^2 and (p - t).a from matrix products (float64: far within its precision)
        d2 = ((points * points).sum(axis=1)[None] - 2.0 * (tips @ points.T)
              + (tips * tips).sum(axis=1)[:, None])
        cos = ((axes @ points.T - np.einsum("rk,rk->r", tips, axes)[:, None])
               / np.sqrt(np.maximum(d2, 1e-18)))
        with np.errstate(invalid="ignore"):  # unknown cells (NaN) are outside
            inside = cos >= math.cos(0.5 * math.radians(self.model.fwhm_deg))
        w = np.zeros(cos.shape)
        w[inside] = self.model.angular_response(np.arccos(np.minimum(cos[inside], 1.0))
                                                ) ** self.sharpness
        return w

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
                                  depth), amp, above))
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
        spreads every reading once more (about 10 us a reading on a 320 x 180 grid).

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
                           for sp, amp, top in first)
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
            found += [fitted for fitted in second
                      if all(np.linalg.norm(fitted[0].position_mm - f.position_mm)
                             > _RESIDUAL_EXCLUSION_MM for f, _, _ in first)]
            self.weight, self.weighted_rate, self.weighted_counts, self.exposure = saved
        spots = sorted((sp for sp, _, _ in found), key=lambda s: -s.peak_cps)
        # two peaks of one broad region, or a source found in both passes: keep the stronger
        kept: list[HotSpot] = []
        for sp in spots:
            if all(np.linalg.norm(sp.position_mm - k.position_mm) > _PEAK_SEPARATION_MM
                   for k in kept):
                kept.append(sp)
        return kept

    def _unexplained(self, spots: list[_Fitted], counts: NDArray[np.float64],
                     bg: float, tbr: float, fit_readings: int | None = None
                     ) -> list[_Fitted]:
        """The first pass's spots (hottest first) that hotter ones' fitted sources do not explain.

        The tails of two bright sources add up between them, and a bright source's rim can
        pass ``tbr`` times a measured background: such a spot fades once the hotter spots'
        fitted sources are taken from the readings (what CLEAN does in radio astronomy:
        J. A. Hogbom, "Aperture synthesis with a non-regular distribution of interferometer
        baselines", A&AS 1974). A spot is kept when its peak, scaled by the share of the map
        around it (within ``_MARKER_SMOOTH_MM`` of the marker rounded to
        ``_CENTRE_GRID_MM``) that the kept spots' sources leave, still reaches ``tbr`` times
        ``bg``. With ``fit_readings`` that share is measured on at most that many of the
        readings that reach there (evenly spread over the session).
        """
        kept: list[_Fitted] = []
        for sp, amp, top in spots:
            if kept:  # only the readings that reach the spot's neighbourhood count there
                # about the marker to the millimetre: the query goes on incrementally, and
                # the gains are kept, while the marker moves within that
                grid = np.round(sp.position_mm / _CENTRE_GRID_MM) * _CENTRE_GRID_MM
                idx = evenly(self._reaching(grid, _MARKER_SMOOTH_MM), fit_readings)
                # the same place, readings, peak and hotter sources: the same verdict (a spot
                # at a site that nothing new reached while the surgeon scans another)
                key = (grid.tobytes(), len(idx), int(idx[-1]) if len(idx) else -1,
                       sp.peak_cps, bg, tbr,
                       tuple((k.source_mm.tobytes(), a) for k, a, _ in kept))
                verdict = self._verdicts.get(key)
                if verdict is None:
                    verdict = self._explained_share(sp, grid, idx, kept, counts, bg, tbr)
                    if len(self._verdicts) >= _KEPT_FITS:
                        self._verdicts.pop(next(iter(self._verdicts)))
                    self._verdicts[key] = verdict
                if not verdict:
                    continue
            kept.append((sp, amp, top))
        return kept

    def _explained_share(self, spot: HotSpot, grid: NDArray[np.float64],
                         idx: NDArray[np.intp], kept: list[_Fitted],
                         counts: NDArray[np.float64], bg: float, tbr: float) -> bool:
        """Whether a spot's peak, scaled by the share the kept spots leave, still reaches tbr.

        ``grid``: its marker rounded; ``idx``: the readings that reach there (see
        :meth:`_unexplained`).
        """
        gains = self._level_gains(grid, idx)
        if gains is None:
            return False
        g, prior = gains
        t = self._readings.dwell_s
        rows = self._rows(idx)
        expected = sum(a * t[idx] * self._kernel(k.source_mm[None], rows, above[None])[0]
                       for k, a, above in kept)
        left = float(np.maximum(counts[idx] - expected, 0.0) @ g) + prior * bg
        full = float(counts[idx] @ g) + prior * bg
        return bool(spot.peak_cps * left / full >= tbr * bg)

    def _cells_within(self, position: NDArray[np.float64], radius_mm: float
                      ) -> NDArray[np.float64]:
        """(M, 3) the known cells within ``radius_mm`` of a surface point.

        Looked for in a window of the grid about the cell nearest the point (twice as wide
        as the radius over the median cell spacing: the surface is smooth at that scale).
        """
        px = self.camera.project(position)
        if not np.all(np.isfinite(px)):
            return np.zeros((0, 3))
        h, w = self.grid_shape
        i = int(np.clip(round((float(px[1]) - self.step // 2) / self.step), 0, h - 1))
        j = int(np.clip(round((float(px[0]) - self.step // 2) / self.step), 0, w - 1))
        m = math.ceil(2.0 * radius_mm / max(self._spacing_mm(), 1e-6)) + 2
        pts = self.points[max(0, i - m):i + m + 1, max(0, j - m):j + m + 1].reshape(-1, 3)
        with np.errstate(invalid="ignore"):
            return pts[np.linalg.norm(pts - position, axis=1) <= radius_mm]

    def _reaching(self, position: NDArray[np.float64], radius_mm: float) -> NDArray[np.intp]:
        """Indices of the readings whose footprint may reach within ``radius_mm`` of a point.

        Conservative: the angle from the axis to the point is within half the FWHM plus the
        angle the radius subtends from the tip.
        """
        return self._readings.aimed_within(position, radius_mm,
                                           0.5 * math.radians(self.model.fwhm_deg))

    def _level_gains(self, position: NDArray[np.float64], readings: NDArray[np.intp]
                     ) -> tuple[NDArray[np.float64], float] | None:
        """The map's mean value within ``_MARKER_SMOOTH_MM`` of a point as ``counts @ g + c bg``.

        ``readings`` are those that may reach there (:meth:`_reaching`). The mean over those
        cells of each cell's value (its readings' normalised counts weighed by the footprint,
        with ``prior_weight`` of the background ``bg``) is linear in the counts: ``g`` (R,) and
        ``c`` depend only on where the readings and cells are, so they are kept for the spots
        that no new reading reaches (the other sites' while the surgeon scans one). None when
        no cell is there.
        """
        key = (position.tobytes(), len(readings), int(readings[-1]) if len(readings) else -1)
        if key in self._gains:
            return self._gains[key]
        cells = self._cells_within(position, _MARKER_SMOOTH_MM)
        gains = None
        if len(cells):
            log = self._readings
            w = self._footprint_weights(cells, log.tips[readings], log.axes[readings])
            norm = log.dwell_s[readings] * self.model.geometric(log.distance_mm[readings])
            inv_den = 1.0 / (w.sum(axis=0) + self.prior_weight)  # (cells,)
            gains = ((w @ inv_den) / (len(cells) * norm),
                     self.prior_weight * float(inv_den.mean()))
        if len(self._gains) >= _KEPT_FITS:
            self._gains.pop(next(iter(self._gains)))
        self._gains[key] = gains
        return gains
