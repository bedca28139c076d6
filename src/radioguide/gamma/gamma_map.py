"""A persistent gamma map on the tissue surface, with hot spots.

The map's cells are points of the tissue surface seen in a reference view (every ``step``-th
pixel of the reference depth map, reference camera frame), so what was measured stays where it
was measured however the probe moves; when the camera moves, readings are brought into the
reference frame with ``T_ref_cam`` (frame-to-frame registration).

Each reading (counts over a dwell, probe tip and axis) is spread over the cells of its
footprint (within half the FWHM of the axis) with weights ``w = R(theta)^k``, the collimator's
angular response sharpened by ``k`` so that a reading lands near where the probe pointed. Its rate
is normalised by the distance term at the tip-to-surface distance, ``d0^2 / (d + d0)^2``, so
readings from 2 and 3 cm compare. A cell's value is the response-weighted mean of the
normalised rates of the readings that covered it, shrunk towards the background by a prior of
``prior_weight`` (in readings aimed straight at the cell): a plain mean gives a cell that only
the rims of a few footprints reached the full rate of those readings, so the map's peak drifted
to the border of the scan, 10-25 mm from the sources (``bench/hot_spots.py``). The background is
a rate measured over normal tissue when one is given, else the median of the cells' plain means
(which assumes the scan is mostly over normal tissue); a hot spot is a
connected region of cells at ``tbr`` times the background or more whose weighted counts are
significant against the background's Poisson expectation (``p < alpha``). A region with two
peaks is cut between them (watershed), and a region that the hotter spots' fitted sources
explain (two sources' tails adding up between them) is dropped. A hot spot's marker fuses the
region's peak of the map smoothed over ``_MARKER_SMOOTH_MM`` with the place of the point source
that best explains the readings near it under the count model (``SourceFit._locate``),
which also gives the depth and activity (and the subtraction that finds sources hidden on a
brighter one's shoulder). It needs enough readings to be trusted.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radioguide.errors import ConfigError
from radioguide.gamma import deposit_kernels
from radioguide.gamma.counts import CountModel
from radioguide.gamma.grid_ops import SmoothedGrid, grid_normals
from radioguide.gamma.hot_spots import HotSpot, HotSpotSearch
from radioguide.gamma.reading_log import ReadingLog
from radioguide.gamma.source_fit import (
    _KEPT_FITS,
    _RECHECK_GROWTH,
    _REFIT_GROWTH,
    _REFIT_WITHIN_MM,
    _WARM_MM,
)
from radioguide.gamma.warm_starts import WarmStarts
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["GammaMap", "HotSpot"]

_COARSE = 4  # cells: a reading's footprint is found on every 4th cell first
# readings spread at once (a rebuild) beyond this are split over the CPU's cores (at most 4),
# each part on its own arrays, added up after (the same sums within float rounding)
_THREADED_READINGS = 20_000


class GammaMap(HotSpotSearch):
    """Counts accumulated on the surface of a reference view.

    Args:
        surface: The tissue surface in the reference camera.
        model: The probe's count model (angular response, ``d0``).
        step: Cell spacing in reference pixels.
        tissue_mask: Optional (H, W) pixels that are tissue (tools excluded).
        sharpness: A reading is spread with the angular response raised to this power, within
            the footprint (half the FWHM): 1 spreads it as the probe sees, larger values keep
            it nearer the axis (a sharper map; 4 halves the Gaussian's width).
        background_cps: A measured background rate of the probe over normal tissue, cps (e.g.
            a reading away from the tracer before the scan, as gamma-probe practice has it).
            The map's background is then that rate normalised like the readings, not the
            median of the map, which a scan drawn over the sources inflates.
        prior_weight: Weight of a prior at the background rate in each cell's mean, in
            readings aimed straight at the cell (each weighs 1 there, less towards its
            footprint's rim): cells that few readings reached stay near the background instead
            of taking their rate in full.
        coverage_depth_mm: Depth below the surface of the source that the coverage layer
            (:meth:`coverage`) asks about, mm.
    """

    def __init__(self, surface: SurfaceEstimate, model: CountModel | None = None, step: int = 4,
                 tissue_mask: NDArray[np.bool_] | None = None, sharpness: float = 4.0,
                 prior_weight: float = 4.0, background_cps: float | None = None,
                 coverage_depth_mm: float = 5.0) -> None:
        if prior_weight < 0:
            raise ConfigError("prior_weight must be >= 0")
        if background_cps is not None and not background_cps > 0:
            raise ConfigError("background_cps must be > 0")
        self.background_cps = background_cps
        self.model = model or CountModel()
        self.sharpness = float(sharpness)
        self.prior_weight = float(prior_weight)
        self.step = int(step)
        self.camera = surface.camera
        h, w = surface.depth.shape
        vs, us = np.mgrid[step // 2:h:step, step // 2:w:step]
        self.grid_shape = vs.shape
        depth = surface.depth[vs, us]
        known = depth > 0
        if tissue_mask is not None:
            known &= tissue_mask[vs, us]
        self.known = known
        self.pixels = np.stack([us, vs], axis=-1).astype(np.float64)
        pts = np.full((*vs.shape, 3), np.nan)
        pts[known] = self.camera.backproject(self.pixels[known], depth[known])
        self.points = pts
        self.normals = grid_normals(pts)
        self._spacing: float | None = None  # see _spacing_mm
        self._fits = {}
        # the last fits about the map's peaks (source_fit._locate, _from_warm)
        self._warm = WarmStarts(_WARM_MM, _KEPT_FITS, _RECHECK_GROWTH, _REFIT_GROWTH,
                                _REFIT_WITHIN_MM)
        # the hot-spot search's smoothed maps of the live accumulation, kept between
        # refreshes (grid_ops.SmoothedGrid)
        self._smoothings: dict[float, SmoothedGrid] = {}
        # _unexplained's gains, per spot and readings (hot_spots._level_gains)
        self._gains: dict[tuple[bytes, int, int], tuple[NDArray[np.float64], float] | None] = {}
        self._verdicts: dict[tuple[object, ...], bool] = {}  # ...and its verdicts
        n = vs.shape
        self.weight = np.zeros(n)
        self.weighted_rate = np.zeros(n)
        self.weighted_counts = np.zeros(n)
        self.exposure = np.zeros(n)
        self.sensitivity = np.zeros(n)  # the coverage layer's sum, see coverage()
        self.coverage_depth_mm = float(coverage_depth_mm)
        self._readings = ReadingLog()  # reference frame
        self._stale = False  # cells moved since readings were deposited: rebuild spreads them
        cos_half = math.cos(0.5 * math.radians(self.model.fwhm_deg))
        self._cos_half = cos_half
        cosines = np.linspace(cos_half, 1.0, deposit_kernels.TABLE_INTERVALS + 1)
        self._weight_table = self.model.angular_response(
            np.arccos(np.minimum(cosines, 1.0))) ** self.sharpness
        # the coverage source's response, out to the full FWHM from the axis (R >= 1/16)
        cos_wide = math.cos(math.radians(self.model.fwhm_deg))
        wide = np.linspace(cos_wide, 1.0, deposit_kernels.TABLE_INTERVALS + 1)
        self._response_table = self.model.angular_response(np.arccos(np.minimum(wide, 1.0)))
        self._coverage_args = np.array([self.coverage_depth_mm, self.model.d0_mm, cos_wide])

    def update_surface(self, surface: SurfaceEstimate,
                       tissue_mask: NDArray[np.bool_] | None = None) -> None:
        """Move the cells onto a refined surface of the same view; accumulations are kept.

        Cells the refined surface newly covers (holes of the first one, tissue a tool hid)
        join the map where ``tissue_mask`` (the tools' current image excluded) allows.
        """
        vs, us = self.pixels[..., 1].astype(np.intp), self.pixels[..., 0].astype(np.intp)
        depth = surface.depth[vs, us]
        ok = depth > 0
        if tissue_mask is not None:
            ok &= tissue_mask[vs, us]
        ok &= ~(self.known & (self.points[..., 2] == depth))  # cells that move or join
        rows = np.nonzero(ok.any(axis=1))[0]
        if not len(rows):
            return
        self.points[ok] = self.camera.backproject(self.pixels[ok], depth[ok])
        self._spacing = None
        self._fits.clear()
        self._warm.clear()
        self._gains.clear()
        self._verdicts.clear()
        self._smoothings.clear()  # the cell spacing, and so each sigma, may have changed
        self._stale = self._readings.n > 0
        self.known |= ok
        # normals change on the changed rows and their neighbours (central differences)
        h = self.grid_shape[0]
        top, bottom = max(0, int(rows[0]) - 1), min(h, int(rows[-1]) + 2)
        lo, hi = max(0, top - 1), min(h, bottom + 1)
        self.normals[top:bottom] = grid_normals(self.points[lo:hi])[top - lo:bottom - lo]

    def add_reading(self, counts: int, dwell_s: float, tip_mm: ArrayLike, axis_dir: ArrayLike,
                    distance_mm: float, T_ref_cam: NDArray[np.float64] | None = None) -> bool:
        """Deposit one reading.

        Args:
            counts: Counts over the dwell.
            dwell_s: Dwell, s (> 0).
            tip_mm: (3,) probe tip in the current camera frame.
            axis_dir: (3,) probe axis in the current camera frame.
            distance_mm: Tip-to-surface distance along the axis (from the sensing point).
            T_ref_cam: (4, 4) current camera to reference camera (None: the camera is still).

        Returns:
            Whether the reading touched the map.
        """
        tip = np.asarray(tip_mm, dtype=np.float64)
        a = np.asarray(axis_dir, dtype=np.float64)
        if dwell_s <= 0 or not (np.all(np.isfinite(tip)) and np.all(np.isfinite(a))
                                and math.isfinite(distance_mm)):
            return False
        if T_ref_cam is not None:
            tip = T_ref_cam[:3, :3] @ tip + T_ref_cam[:3, 3]
            a = T_ref_cam[:3, :3] @ a
        a = a / np.linalg.norm(a)
        hit = tip + distance_mm * a
        if not self._deposit(np.array([float(counts)]), np.array([float(dwell_s)]), tip[None],
                             a[None], hit[None])[0]:
            return False
        self._readings.append(float(counts), float(dwell_s), tip, a, hit, float(distance_mm))
        return True

    def _deposit(self, counts: NDArray[np.float64], dwell_s: NDArray[np.float64],
                 tips: NDArray[np.float64], axes: NDArray[np.float64],
                 hits: NDArray[np.float64], counts_only: bool = False) -> NDArray[np.bool_]:
        """Spread readings (tips, unit axes, sensing points (n, 3)) over their footprints.

        Each is weighed on the cells of its footprint (:mod:`~radioguide.gamma.deposit_kernels`:
        found on every ``_COARSE``-th cell first, in a window about the sensing point twice
        the footprint's radius on a surface facing the probe, then cell by cell in the box
        around it). Unknown cells (NaN points) weigh 0. With ``counts_only`` only the
        weighted rates and counts are added to (the same readings spread on the same cells
        with other counts). More than ``_THREADED_READINGS`` readings (a rebuild) are split
        over the CPU's cores, each part spread on arrays of its own (the kernel releases the
        GIL), and the parts added up.

        Returns:
            (n,) which readings reached a cell.
        """
        distance = np.linalg.norm(hits - tips, axis=1)
        g = self.model.geometric(distance)
        values = np.stack([counts / dwell_s / g, counts, dwell_s * g, dwell_s], axis=1)
        reach_mm = distance * math.tan(0.5 * math.radians(self.model.fwhm_deg))
        window = (2.0 * reach_mm / max(self._spacing_mm(), 1e-6)).astype(np.int64) + 2 * _COARSE
        cam = self.camera.K
        intrinsics = np.array([cam[0, 0], cam[1, 1], cam[0, 2], cam[1, 2]])
        tips, axes, hits = (np.ascontiguousarray(a) for a in (tips, axes, hits))
        own = (self.weight, self.weighted_rate, self.weighted_counts, self.exposure,
               self.sensitivity)

        def part(span: slice, out: tuple[NDArray[np.float64], ...]) -> NDArray[np.bool_]:
            return deposit_kernels.deposit(
                self.points, self.normals, *out, intrinsics, self.step, _COARSE,
                window[span], self._cos_half, self._weight_table, self._coverage_args,
                self._response_table, tips[span], axes[span], hits[span], values[span],
                counts_only)

        n = len(tips)
        workers = min(os.cpu_count() or 1, 4, max(1, n // _THREADED_READINGS))
        if workers == 1:
            return part(slice(None), own)
        edges = np.linspace(0, n, workers + 1).astype(int)
        spans = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        outs = [own] + [tuple(np.zeros_like(a) for a in own) for _ in spans[1:]]
        with ThreadPoolExecutor(workers) as pool:
            touched = list(pool.map(part, spans, outs))
        for out in outs[1:]:
            for mine, theirs in zip(own, out, strict=True):
                mine += theirs
        return np.concatenate(touched)

    def rebuild(self, counts: NDArray[np.float64] | None = None) -> None:
        """Deposit every reading again on the current cells.

        The surface is refined while a session runs (:meth:`update_surface`); a reading
        deposited early weighted the cells where they were then. Rebuilding spreads all
        readings over the final surface, as if it had been known from the start. With the
        measured counts it returns at once while no cell moved since the readings were spread.

        Args:
            counts: Optional counts per reading replacing the measured ones (e.g. what is
                left once known sources are subtracted).
        """
        if counts is None and not self._stale:
            return  # every reading was spread on the cells as they are
        # other counts on the cells the readings were spread on: the weights, exposures and
        # coverage stay (they depend only on where the readings and cells are)
        counts_only = not self._stale
        for arr in (self.weighted_rate, self.weighted_counts) if counts_only else (
                self.weight, self.weighted_rate, self.weighted_counts, self.exposure,
                self.sensitivity):
            arr[:] = 0.0
        self._fits.clear()  # the counts changed (the gains depend on the geometry alone)
        log = self._readings
        c = log.counts if counts is None else np.asarray(counts, dtype=np.float64)
        if log.n:
            self._deposit(c.copy(), log.dwell_s.copy(), log.tips, log.axes, log.hits,
                          counts_only)
        if counts is None:
            self._stale = False

    def clear(self) -> None:
        """Forget every reading (the cells and the surface stay)."""
        self._readings.clear()
        self._gains.clear()
        self._verdicts.clear()
        self._warm.clear()
        self._stale = True
        self.rebuild()

    def coverage(self, activity_mbq: float = 1.0) -> NDArray[np.float64]:
        """(rows, cols) counts a source would have given the session's readings, per cell.

        The "could we have missed it" layer: a source of ``activity_mbq`` ``coverage_depth_mm``
        below each cell (along its inward normal), seen through the count model by every
        reading whose footprint reached the cell (its angular response out to the full FWHM
        from the axis; attenuated along the depth). Where this is low, a source there would
        have counted little above the background: the tissue was not scanned well enough to
        rule one out. 0 on cells no reading reached, NaN on unknown cells.
        """
        out = (activity_mbq * self.model.sensitivity_cps_per_mbq
               * math.exp(-self.model.mu_per_mm * self.coverage_depth_mm) * self.sensitivity)
        return np.where(self.known, out, np.nan)

    @property
    def readings_nbytes(self) -> int:
        """Bytes the map holds for its readings (what grows with the session)."""
        return self._readings.nbytes

    @property
    def n_readings(self) -> int:
        """Readings deposited."""
        return self._readings.n
