"""The hot spots' sources: what they explain of each other, and their joint refit.

The half of :class:`~radioguide.gamma.hot_spots.HotSpotSearch` that works on the spots once
found (a mixin over the map's cells and readings): whether a spot is what hotter spots'
fitted sources leave (:meth:`SpotSources._unexplained`, CLEAN's test), and the end-of-session
analysis's refit of every spot's source on wider readings, jointly with its neighbours'
(:meth:`SpotSources._refitted`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.grid_ops import evenly
from radioguide.gamma.source_fit import (
    _CENTRE_GRID_MM,
    _KEPT_FITS,
    _WIDE_SENSED_MM,
    SourceFit,
)

__all__ = ["HotSpot", "SpotSources"]

_MARKER_SMOOTH_MM = 2.5  # the map's peak is that of the map smoothed this much
# the end-of-session refit fits a spot's source jointly with the other spots' this near it
# (their flanks reach the refit's readings: within 20 mm of its peak, a footprint beyond)
_JOINT_WITHIN_MM = 40.0
_REFIT_ROUNDS = 2  # rounds of that joint refit (backfitting: _refitted)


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


# a hot spot, its source's fitted amplitude, the surface point straight above the source and
# the smoothed map's peak it was fitted about (flat index)
_Fitted = tuple[HotSpot, float, NDArray[np.float64], int]


class SpotSources(SourceFit):
    """The found spots' sources over a map's cells and readings (mixed into ``GammaMap``).

    The map's attributes are :class:`~radioguide.gamma.source_fit.SourceFit`'s; the spots'
    test keeps its gains (``_gains``) and verdicts (``_verdicts``, on the measured counts)
    between refreshes.
    """

    _gains: dict[tuple[bytes, int, int], tuple[NDArray[np.float64], float] | None]
    _verdicts: dict[tuple[object, ...], bool]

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

    def _refitted(self, first: list[_Fitted], second: list[_Fitted],
                  counts: NDArray[np.float64], fit_readings: int | None) -> list[_Fitted]:
        """The end-of-session analysis's spots, each source fitted again on wider readings.

        A fit on the readings that sensed within ``_SENSED_WITHIN_MM`` of its map's peak is
        kept from a neighbour's pull, but on a short scan (a 4 s pass over a site, 100
        readings) it leaves the source's flank unused, and with it what tells a source's depth
        from its place along the probe's lean (bench/two_sites.py). Each spot's source is
        fitted again about the same peak on the readings within ``_WIDE_SENSED_MM``, jointly
        with its neighbours' sources (within ``_JOINT_WITHIN_MM``), each at its fitted place
        with a free amplitude: a first-pass spot's with the other first-pass spots' (two
        rounds of backfitting, the first from nothing: T. Hastie and R. Tibshirani,
        "Generalized additive models", Statistical Science 1986), a second-pass spot's with
        the first pass's as refitted. A weak source on a bright one's shoulder that the
        subtraction found is then not pulled into the bright one's place. A first-pass fit
        takes no second-pass spot in: those include what an imperfect subtraction leaves
        beside a source, and such a spot, fitted with it, took the source's flank (two-site
        seed 7: A 6.0 mm off, against 2.3 alone). A spot whose refit finds too few readings
        keeps its fit.
        """
        out = list(first)
        for round_ in range(_REFIT_ROUNDS):
            for i, fitted in enumerate(out):
                with_ = [j for j in range(len(out)) if j != i and (round_ > 0 or j < i)]
                out[i] = self._refit(fitted, [out[j] for j in with_], counts, fit_readings)
        return out + [self._refit(fitted, out, counts, fit_readings) for fitted in second]

    def _refit(self, fitted: _Fitted, others: list[_Fitted], counts: NDArray[np.float64],
               fit_readings: int | None) -> _Fitted:
        """One spot's source fitted on the wider readings with others' (:meth:`_refitted`)."""
        sp, _, _, map_peak = fitted
        near = [o for o in others
                if np.linalg.norm(o[0].source_mm - sp.source_mm) <= _JOINT_WITHIN_MM]
        fixed = (np.array([o[0].source_mm for o in near]).reshape(-1, 3),
                 np.array([o[2] for o in near]).reshape(-1, 3))
        refit = self._locate(map_peak, counts, fit_readings, sensed_mm=_WIDE_SENSED_MM,
                             others=fixed)
        if refit is None:
            return fitted
        marker, source, above, depth, amp = refit
        pix = np.asarray(self.camera.project(marker), np.float64).reshape(2)
        return (replace(sp, position_mm=marker, pixel=pix, source_mm=source, depth_mm=depth),
                amp, above, map_peak)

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
        for fitted in spots:
            sp = fitted[0]
            if kept:  # only the readings that reach the spot's neighbourhood count there
                # about the marker to the millimetre: the query goes on incrementally, and
                # the gains are kept, while the marker moves within that
                grid = np.round(sp.position_mm / _CENTRE_GRID_MM) * _CENTRE_GRID_MM
                idx = evenly(self._reaching(grid, _MARKER_SMOOTH_MM), fit_readings)
                # the same place, readings, peak and hotter sources: the same verdict (a spot
                # at a site that nothing new reached while the surgeon scans another)
                key = (grid.tobytes(), len(idx), int(idx[-1]) if len(idx) else -1,
                       sp.peak_cps, bg, tbr,
                       tuple((k.source_mm.tobytes(), a) for k, a, _, _ in kept))
                verdict = self._verdicts.get(key)
                if verdict is None:
                    verdict = self._explained_share(sp, grid, idx, kept, counts, bg, tbr)
                    if len(self._verdicts) >= _KEPT_FITS:
                        self._verdicts.pop(next(iter(self._verdicts)))
                    self._verdicts[key] = verdict
                if not verdict:
                    continue
            kept.append(fitted)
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
                       for k, a, above, _ in kept)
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
