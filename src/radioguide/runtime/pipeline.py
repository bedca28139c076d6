"""The main job, frame by frame: tracking, surface, sensing area, counts, gamma map, AR view.

One :class:`ArPipeline` per session, composed of injected stages
(:mod:`radioguide.runtime.stages`): a tracker (default: the marker tracker, mono fast path and
stereo refinement), a surface source (default: stereo SGBM + WLS; or a trained depth network,
which also serves mono recordings; or none, with a fixed surface) and an optional tool
segmenter. Each frame: track the probe; update the surface (on the first frame and then every
``surface_every`` frames, fused over time); find the sensing point
and footprint; deposit the frame's counts on the gamma map (anchored to the first surface's
view; with ``camera_moves`` each frame is registered to it, and to keyframes once the view has
drifted from it, and the map grows with each view the camera rests on that shows new tissue:
:class:`~radioguide.gamma.mosaic.GammaMosaic`); refresh the hot spots; draw the
overlay. Every stage is
timed.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.ar.overlay import draw_ar
from radioguide.errors import ConfigError, DataError
from radioguide.gamma.anchoring import FrameAnchor
from radioguide.gamma.counts import CountModel
from radioguide.gamma.gamma_map import GammaMap, HotSpot
from radioguide.gamma.mosaic import GammaMosaic
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import invert_transform, rotation_angle
from radioguide.geometry.stereo import StereoRig
from radioguide.marker.design import MarkerDesign
from radioguide.runtime.config import PipelineConfig
from radioguide.runtime.frame import FrameOutput
from radioguide.runtime.stages import SurfaceSource, ToolSegmenter, Tracker
from radioguide.runtime.surfaces import StereoSurface
from radioguide.sensing.footprint import collimator_footprint
from radioguide.sensing.intersect import intersect_surface
from radioguide.surface.depth_map import SurfaceEstimate
from radioguide.surface.fusion import DepthFusion
from radioguide.tracking import MarkerTracker, TrackResult

__all__ = ["ArPipeline", "FrameOutput", "PipelineConfig"]

STAGES = ("track", "surface", "sensing", "gamma", "overlay")
# the camera rests on a site (see ArPipeline._grow_map): moved under these over these frames
_REST_FRAMES = 10
_REST_MM = 3.0
_REST_DEG = 2.0


def _probe_silhouette(camera_shape: tuple[int, int], res: TrackResult, camera: PinholeCamera,
                      radius_mm: float, length_mm: float = 60.0) -> NDArray[np.bool_]:
    """Image region of the tracked probe (body and the grasper/cable behind it), dilated."""
    mask = np.zeros(camera_shape, np.uint8)
    if not res.detected:
        return mask.astype(bool)
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    zs = np.linspace(-length_mm, 0, 12)
    ring = np.array([[2 * radius_mm * np.cos(a), 2 * radius_mm * np.sin(a), z]
                     for a in ang for z in zs])
    pts = ring @ res.T_cam_probe[:3, :3].T + res.T_cam_probe[:3, 3]
    px = camera.project(pts)
    px = px[np.all(np.isfinite(px), axis=1)]
    if len(px) < 3:
        return mask.astype(bool)
    hull = cv2.convexHull(px.astype(np.int32))
    cv2.fillConvexPoly(mask, hull, 1)
    # dilated within the hull's box widened by the kernel's reach (the same mask, cheaper)
    h, w = camera_shape
    x, y, bw, bh = cv2.boundingRect(hull)
    x0, y0 = max(0, x - 8), max(0, y - 8)
    x1, y1 = min(w, x + bw + 8), min(h, y + bh + 8)
    out = np.zeros(camera_shape, bool)
    if x1 > x0 and y1 > y0:
        out[y0:y1, x0:x1] = cv2.dilate(mask[y0:y1, x0:x1], np.ones((15, 15), np.uint8)) > 0
    return out


class ArPipeline:
    """Tracking to AR view for one recording.

    Args:
        rig: The stereo calibration (its left camera for mono recordings), or one camera's
            (a one-camera calibration: then ``surface`` or ``surface_source`` is needed).
        design: The marker on the probe.
        config: Settings.
        model: The probe's count model (angular response for the map).
        surface: A fixed surface (e.g. from SfM or structured light); the session then has no
            surface source.
        tracker: The probe tracker (default: :class:`~radioguide.tracking.MarkerTracker`,
            using the right view as ``config.stereo_tracking`` says).
        surface_source: Where the surface comes from (default without ``surface``:
            :class:`~radioguide.runtime.surfaces.StereoSurface` with ``config``'s matcher
            settings; e.g. :class:`~radioguide.runtime.surfaces.NetworkSurface` for a trained
            depth network).
        segmenter: A tool segmenter (e.g.
            :class:`radioguide.segmentation.inference.NetworkSegmenter`); the gamma map is
            never drawn over its instruments nor over the tracked probe's silhouette.
        surface_schedule: Replays the surface updates of a session that ran them in the
            background (``config.surface_async``): ``{computed_from_frame: installed_at_frame}``
            as its ``frames.jsonl`` gives them (``surface_update_from``). Each is computed on
            its frame and installed on the frame the session installed it, so the replay sees
            the surfaces the session saw, whatever the timing.
    """

    def __init__(self, rig: StereoRig | PinholeCamera, design: MarkerDesign,
                 config: PipelineConfig | None = None, model: CountModel | None = None,
                 surface: SurfaceEstimate | None = None, tracker: Tracker | None = None,
                 surface_source: SurfaceSource | None = None,
                 segmenter: ToolSegmenter | None = None,
                 surface_schedule: Mapping[int, int] | None = None) -> None:
        self.rig: StereoRig | None = rig if isinstance(rig, StereoRig) else None
        self.camera: PinholeCamera = rig.left if isinstance(rig, StereoRig) else rig
        self.design = design
        self.config = config or PipelineConfig()
        self.model = model or CountModel()
        self.tracker: Tracker = tracker or MarkerTracker(rig, design,
                                                         self.config.stereo_tracking)
        if surface_source is None and surface is None:
            if self.rig is None:
                raise ConfigError("one camera gives no stereo surface: give the pipeline a "
                                  "surface or a surface source")
            surface_source = StereoSurface(self.rig, self.config.stereo,
                                           self.config.update_depth_margin,
                                           self.config.update_cross_check)
        self.surface_source = surface_source
        self.fusion = DepthFusion()
        self.anchor: FrameAnchor | None = None
        self.T_ref_cam: NDArray[np.float64] | None = None
        self.surface = surface
        self.gamma_map: GammaMap | None = None  # the reference view's map
        self.mosaic: GammaMosaic | None = None  # with camera_moves: every site's patches
        self.hot_spots: list[HotSpot] = []
        self.segmenter = segmenter
        self._n = 0
        self._worker: ThreadPoolExecutor | None = None
        self._keyframe_inliers = 0  # RANSAC inliers just after the last keyframe
        self._recent_T: deque[NDArray[np.float64]] = deque(maxlen=_REST_FRAMES)
        self._last_patch_try = 0  # the frame the mosaic last tried a new patch
        self._recent: deque[tuple[float, int, float]] = deque()  # (time, counts, dwell)
        self._schedule = dict(surface_schedule) if surface_schedule is not None else None
        self._installed_from: int | None = None  # the frame this frame's new surface is from
        self._sensed_rows: tuple[float, float] | None = None  # image rows sensed last frame
        self._time_s = 0.0  # the last frame's time
        # a background surface update: (its future, its left frame, its tissue mask, the
        # frame it is computed from, the frame a replay installs it at or None)
        self._pending: tuple[Future[SurfaceEstimate], NDArray[np.uint8], NDArray[np.bool_],
                             int, int | None] | None = None

    def _depth(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None,
               rows: tuple[int, int] | None = None) -> SurfaceEstimate:
        """This frame's surface from the source, fused with the earlier ones.

        Not fused when the camera moves (each surface is then on its own view).
        """
        assert self.surface_source is not None
        depth = self.surface_source.estimate(left, right, self.surface, rows)
        return depth if self.config.camera_moves else self.fusion.add(depth)

    def _update_rows(self) -> tuple[int, int] | None:
        """The rows a stereo update matches: those sensed last frame, widened (None: all)."""
        band = self.config.update_band
        if (band is None or self._sensed_rows is None or self.surface is None
                or self.config.camera_moves or self.surface_source is None
                or not self.surface_source.matches_rows):
            return None
        margin = band * self.camera.height
        top = max(0, math.floor(self._sensed_rows[0] - margin))
        bottom = min(self.camera.height, math.ceil(self._sensed_rows[1] + margin) + 1)
        return (top, bottom) if bottom > top else None

    def _install(self, surface: SurfaceEstimate, left: NDArray[np.uint8],
                 tissue: NDArray[np.bool_], from_frame: int) -> None:
        cfg = self.config
        self.surface = surface
        self._installed_from = from_frame
        if self.gamma_map is None:
            self.gamma_map = GammaMap(self.surface, self.model, cfg.map_step, tissue,
                                      background_cps=cfg.background_cps)
            if cfg.camera_moves:
                self.anchor = FrameAnchor(left, self.surface, tissue)
                if cfg.grow_map:
                    self.mosaic = GammaMosaic(self.gamma_map)
        elif not cfg.camera_moves:
            self.gamma_map.update_surface(self.surface, tissue)

    def _collect(self, wait: bool) -> None:
        """Install the background surface when it is ready (or once it is, with ``wait``)."""
        if self._pending is None:
            return
        future, left, tissue, from_frame, install_at = self._pending
        ready = future.done() if install_at is None else install_at <= self._n
        if wait or ready:
            self._pending = None
            self._install(future.result(), left, tissue, from_frame)

    def _keyframe(self, left: NDArray[np.uint8], res: TrackResult,
                  T_ref_cam: NDArray[np.float64] | None) -> None:
        """Make a registered frame a keyframe once half the matches of the last one are gone."""
        anchor = self.anchor
        if anchor is None or T_ref_cam is None or self.surface is None:
            return
        if self._keyframe_inliers == 0:
            self._keyframe_inliers = anchor.last_inliers
        elif anchor.last_inliers < 0.7 * self._keyframe_inliers:
            tissue = ~_probe_silhouette(left.shape[:2], res, self.camera, self.design.radius_mm)
            if anchor.add_view(left, self.surface, T_ref_cam, tissue):
                self._keyframe_inliers = 0  # the next registration sets the new level

    def _grow_map(self, T_ref_cam: NDArray[np.float64], tracked_probe: NDArray[np.bool_]
                  ) -> None:
        """Add the view's surface to the mosaic once the camera rests on tissue it shows newly.

        The camera rests when its registration moved under ``_REST_MM`` and ``_REST_DEG`` over
        the last ``_REST_FRAMES`` registered frames: a site's view, not a frame of a pan (its
        keyframes register the frames; a patch per pan keyframe would cut a site into strips).
        Tried at most every ``_REST_FRAMES`` frames. On a rest the view also fills the
        patches' holes (the tissue their probe hid).
        """
        if self.mosaic is None or self.surface is None:
            return
        self._recent_T.append(T_ref_cam)
        if (len(self._recent_T) < _REST_FRAMES
                or self._n - self._last_patch_try < _REST_FRAMES):
            return
        motion = invert_transform(self._recent_T[0]) @ T_ref_cam
        if (np.linalg.norm(motion[:3, 3]) > _REST_MM
                or math.degrees(rotation_angle(motion[:3, :3])) > _REST_DEG):
            return
        self._last_patch_try = self._n
        self.mosaic.fill_holes(self.surface, T_ref_cam, ~tracked_probe)
        self.mosaic.add_patch(self.surface, T_ref_cam, ~tracked_probe)

    def _update_surface(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None,
                        res: TrackResult) -> None:
        cfg = self.config
        source = self.surface_source
        if source is None or (right is None and source.needs_right):
            return
        self._collect(wait=False)
        due = self.surface is None or cfg.camera_moves or (
            cfg.surface_every > 0 and self._n % cfg.surface_every == 0)
        if not due:
            return
        # in the background (live), the first surface too: the view starts at once, sensing
        # once the surface is ready (a full first search takes ~0.5 s at 1280 x 720)
        background = cfg.surface_async and not cfg.camera_moves
        if background and self._pending is not None:
            return  # the last update is still running
        tissue = ~_probe_silhouette(left.shape[:2], res, self.camera, self.design.radius_mm)
        if background:
            if self._worker is None:
                self._worker = ThreadPoolExecutor(1, thread_name_prefix="surface")
            left_copy, right_copy = left.copy(), None if right is None else right.copy()
            self._pending = (self._worker.submit(self._depth, left_copy, right_copy,
                                                 self._update_rows()), left_copy, tissue,
                             self._n, None)
            return
        self._install(self._depth(left, right, self._update_rows()), left, tissue, self._n)

    def _replay_surface(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None,
                        res: TrackResult, schedule: dict[int, int]) -> None:
        """The surface updates of ``surface_schedule``: computed now, installed when due."""
        source = self.surface_source
        if source is None or (right is None and source.needs_right):
            return
        self._collect(wait=False)
        install_at = schedule.get(self._n)
        if install_at is None:
            # not an update the session installed; the first too: a session that ended before
            # its first surface was ready had none on any frame
            return
        tissue = ~_probe_silhouette(left.shape[:2], res, self.camera, self.design.radius_mm)
        surface = self._depth(left, right, self._update_rows())
        if install_at <= self._n:
            self._install(surface, left, tissue, self._n)
            return
        done: Future[SurfaceEstimate] = Future()
        done.set_result(surface)
        self._pending = (done, left.copy(), tissue, self._n, install_at)

    def process(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None = None,
                time_s: float = 0.0, counts: int = 0, dwell_s: float = 0.0) -> FrameOutput:
        """Run every stage on one frame.

        Args:
            left: (H, W, 3) uint8 RGB left frame.
            right: Right frame (stereo tracking and surface), or None.
            time_s: Its time stamp.
            counts: Gamma counts read during this frame.
            dwell_s: Their dwell (0: no reading).

        Returns:
            The frame's output.

        Raises:
            DataError: If a frame's size differs from the calibration.
        """
        cam = self.camera
        if left.shape[:2] != (cam.height, cam.width) or (
                right is not None and right.shape[:2] != (cam.height, cam.width)):
            raise DataError(f"frame {self._n}: size differs from the calibration "
                            f"({cam.width}x{cam.height})")
        lat: dict[str, float] = {}
        t0 = time.perf_counter()
        res = self.tracker.process(left, right, time_s)
        lat["track"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._installed_from = None
        if self._schedule is not None:
            self._replay_surface(left, right, res, self._schedule)
        else:
            self._update_surface(left, right, res)
        if self.surface_source is None and self.gamma_map is None and self.surface is not None:
            self.gamma_map = GammaMap(self.surface, self.model, self.config.map_step,
                                      background_cps=self.config.background_cps)
        lat["surface"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        sensing = footprint = None
        if res.detected and self.surface is not None:
            sensing = intersect_surface(self.surface, res.tip_mm, res.axis_dir, self.rig)
            if sensing.found:
                footprint = collimator_footprint(self.surface, res.tip_mm, res.axis_dir,
                                                 self.model.fwhm_deg, n_rays=24,
                                                 max_distance_mm=2.0 * sensing.distance_mm + 10)
        self._sensed_rows = None  # not sensing: the next update matches the whole frame
        if footprint is not None and sensing is not None:  # a footprint has a sensing point
            y = np.append(footprint.pixels[:, 1], sensing.pixel_left[1])
            self._sensed_rows = (float(y.min()), float(y.max()))
        lat["sensing"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        anchored = True
        tracked_probe = None
        if self.anchor is not None and self._n > 0:
            tracked_probe = _probe_silhouette(left.shape[:2], res, self.camera,
                                              self.design.radius_mm)
            # the frame's own depth steadies its pose, when the surface is of this frame
            own = self.surface if self._installed_from == self._n else None
            T = self.anchor.register(left, tracked_probe, own)
            anchored = T is not None
            self.T_ref_cam = T if T is not None else self.T_ref_cam
            self._keyframe(left, res, T)
            if T is not None:
                self._grow_map(T, tracked_probe)
        target = self.explored_map
        if target is not None and sensing is not None and sensing.found and dwell_s > 0 \
                and anchored:
            target.add_reading(counts, dwell_s, res.tip_mm, res.axis_dir, sensing.distance_mm,
                               self.T_ref_cam)
        if self._n % self.config.hot_every == 0:
            # the subtraction pass is kept for the end of the session: it spreads every
            # reading again
            self._refresh_hot_spots()
        lat["gamma"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = FrameOutput(self._n, time_s, res, sensing, footprint, counts, dwell_s,
                          list(self.hot_spots), lat, None, self._window_rate(time_s, counts,
                                                                             dwell_s),
                          self._installed_from)
        if self.config.draw:
            T_cam_ref = None if self.T_ref_cam is None else invert_transform(self.T_ref_cam)
            tools = None  # only the gamma map is kept off the instruments
            if self.gamma_map is not None:
                tools = (tracked_probe if tracked_probe is not None else _probe_silhouette(
                    left.shape[:2], res, self.camera, self.design.radius_mm))
                if self.segmenter is not None:
                    tools |= np.asarray(self.segmenter.predict_mask(left), dtype=bool)
            out.image = draw_ar(left, cam, res.detected, res.tip_mm if res.detected else None,
                                sensing, footprint, out.window_rate_cps, self.explored_map,
                                self.hot_spots, T_cam_ref, self.config.style, tools,
                                self.config.background_cps)
        lat["overlay"] = time.perf_counter() - t0
        self._n += 1
        return out

    def _window_rate(self, time_s: float, counts: int, dwell_s: float) -> float | None:
        """Counts over dwell of the readings within ``rate_window_s`` up to this one."""
        if dwell_s > 0:
            self._recent.append((time_s, counts, dwell_s))
        self._time_s = time_s
        kept = max(self.config.rate_window_s, self.config.background_window_s)
        while self._recent and self._recent[0][0] <= time_s - kept + 1e-9:
            self._recent.popleft()
        return self._rate_since(time_s - self.config.rate_window_s)

    def _rate_since(self, start_s: float) -> float | None:
        """Counts over dwell of the kept readings after ``start_s`` (None: none)."""
        recent = [r for r in self._recent if r[0] > start_s + 1e-9]  # frame times carry rounding
        dwell = sum(r[2] for r in recent)
        return sum(r[1] for r in recent) / dwell if dwell > 0 else None

    def take_background(self) -> float | None:
        """Take a background reading now: the rate of the last ``background_window_s``.

        For the probe held over normal tissue; the map and the hot spots are then relative to
        it (:meth:`set_background`). Nothing changes without a reading in the window.

        Returns:
            The background, cps (None: no reading in the window).
        """
        if not self._recent:
            return None
        rate = self._rate_since(self._time_s - self.config.background_window_s)
        if rate is not None and rate > 0:
            self.set_background(rate)
            return rate
        return None

    @property
    def explored_map(self) -> GammaMap | GammaMosaic | None:
        """The map over everything explored: the mosaic when the camera moves, else the map."""
        return self.mosaic if self.mosaic is not None else self.gamma_map

    def set_background(self, cps: float | None) -> None:
        """Use a measured background rate from now on (None: estimated from the map)."""
        self.config = replace(self.config, background_cps=cps)
        target = self.explored_map
        if target is not None:
            target.background_cps = cps
        self._refresh_hot_spots()

    def clear_map(self) -> None:
        """Forget every reading deposited so far (the map starts again on this surface)."""
        target = self.explored_map
        if target is not None:
            target.clear()
        self.hot_spots = []

    def _refresh_hot_spots(self) -> None:
        target = self.explored_map
        if target is not None:
            self.hot_spots = target.hot_spots(self.config.tbr, self.config.alpha,
                                              second_pass=False)

    def finish(self) -> list[HotSpot]:
        """Final hot spots over everything read (all readings spread on the final surface)."""
        self._collect(wait=True)
        if self._worker is not None:
            self._worker.shutdown()
            self._worker = None
        target = self.explored_map
        if target is not None:
            if self.surface_source is not None:
                target.rebuild()
            self.hot_spots = target.hot_spots(self.config.tbr, self.config.alpha)
        return self.hot_spots
