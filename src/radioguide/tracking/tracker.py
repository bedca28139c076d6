"""Track the probe frame by frame: detect, identify and pose the marker, or follow it.

Per frame: search near the last pose (fast path) or the whole image (when lost); group the
features into lines; pose every unit of two neighbouring lines (:mod:`radioguide.tracking.pose`)
and keep the best after refinement on all features. When that fails, the last frame's
identified features are followed with pyramidal Lucas-Kanade (J.-Y. Bouguet, "Pyramidal
implementation of the affine Lucas Kanade feature tracker", 2001) with a forward-backward check,
and posed again. A probe that cannot be found is a result: ``detected`` False, NaN pose.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.marker.design import FACE_KINDS, MarkerDesign
from radioguide.tracking.detect import (
    Detections,
    DetectorParams,
    detect_features,
    green_mask,
    marker_boxes,
)
from radioguide.tracking.face import estimate_face_pose, face_rings
from radioguide.tracking.flow import follow_features
from radioguide.tracking.lines import (
    FeatureLine,
    axis_direction,
    group_lines,
    units_beside_pairs,
)
from radioguide.tracking.pose import (
    PoseEstimate,
    estimate_unit_pose,
    facing_cosines,
    pose_spread,
    refine_pose,
    stripe_box,
    stripe_score,
)
from radioguide.tracking.refine import MIN_FACING, features_near
from radioguide.tracking.result import TrackResult
from radioguide.tracking.tip_end import shift_by_tip_end
from radioguide.utils.deblur import deblur_region, estimate_line_blur
from radioguide.utils.srgb import srgb_to_linear

__all__ = ["ProbeTracker"]

# the quickest path (_from_prediction) keeps a pose only if it has most of the last frame's
# features and they fix it well (first-order spread: a pose on two lines of features can tilt)
_QUICK_KEEPS = 0.9
_QUICK_AXIS_SD_DEG = 0.5
_QUICK_TIP_SD_MM = 0.3
_MIN_STRIPE = 0.2  # stripe score a detected pose needs (see pose.stripe_score)
# a pose followed from the last frame that fits worse than this is checked against a fresh
# identification (good fits are 0.2-0.4 px; a followed pose that slid into the wrong one of two
# near-planar solutions fitted at 0.7-2 px and stayed there for tens of frames in the demo)
_SUSPECT_ERR_PX = 0.45
_CONFIDENT_ERR_PX = 0.6  # a full-frame pose this good that finds all it expects ends the search
_MIN_STREAK_PX = 3.0  # a shorter streak leaves the features to the detector as they are
# a cepstral peak shallower than this is taken for the image's own structure (streaks on the
# phantom's views stood 8-53 robust deviations deep; a sharp marker's pattern makes peaks of
# 3-25 too, so this spares only the flattest views, and the pose checks catch a wrong streak)
_MIN_STREAK_DEPTH = 6.0
# the streak as found, then shorter: on sharp phantom views blurred by a known 5-10 px streak
# the cepstrum found it -3 to +11 % long (+2 to +16 % under a 2.7 px camera shake; 2 of 30
# far off), and a streak along the pattern's pitch 9.8 px where the motion gives about 7;
# Richardson-Lucy with too long a streak rings over the features. A pose from the shorter one
# must be clearly supported: unchecked, one far view was posed 137 mm off (stripe 0.73, 13 of
# 20 features expected)
_STREAK_SCALES = (1.0, 0.8)
# a pose whose tip the features fix to this first-order standard deviation gets half the quality
# (clean phantom views: 0.02-0.16 mm at 50-100 mm, 0.07-0.38 at 100-150, 0.24-1.17 at 150-220;
# there a 2.5 px blur moved poses by 3-8 mm at spreads of 0.9-2.2 mm)
_TIP_SD_SCALE_MM = 1.0
_LONG_LINE = 5  # features a line needs to be posed with a neighbour of two
# such a pose rests on two features across: its stripe must confirm it clearly (a far streaked
# view gave one 27 mm off with a stripe score of 0.22; the true ones seen scored 0.64-1)
_PAIR_MIN_STRIPE = 0.5


def _pattern(kinds: NDArray[np.str_]) -> str:
    has_d = bool(np.any(np.char.endswith(kinds.astype(str), "dot")))
    has_v = bool(np.any(kinds == "vertex"))
    return "both" if has_d and has_v else ("dots" if has_d else ("vertices" if has_v else "none"))


def _pitch(line: FeatureLine) -> float:
    """Median image spacing of one row step along a line, px."""
    gaps = np.linalg.norm(np.diff(line.points, axis=0), axis=1) / np.maximum(np.diff(line.steps), 1)
    return float(np.median(gaps))


def _choose(posed: list[PoseEstimate]) -> PoseEstimate | None:
    """The best-supported pose whose stripe is confirmed.

    A confirmed pose resting on far fewer features than an unconfirmed one is not trusted: the
    unconfirmed one is returned, and fails the caller's stripe test (a miss, not a wrong pose).
    """
    if not posed:
        return None
    def key(e: PoseEstimate) -> tuple[int, float]:
        return len(e.image_points), -e.reproj_err_px

    best = max(posed, key=key)
    confirmed = [e for e in posed if e.stripe > _MIN_STRIPE]
    if confirmed:
        best_confirmed = max(confirmed, key=key)
        if 1.5 * len(best_confirmed.image_points) >= len(best.image_points):
            return best_confirmed
    return best


def _green_mask(det: Detections, shape: tuple[int, int]) -> NDArray[np.bool_]:
    """(H, W) the detected stripe pixels."""
    mask = np.zeros(shape, bool)
    g = det.green.astype(int)
    mask[g[:, 1], g[:, 0]] = True
    return mask


def _to_T(est: PoseEstimate) -> NDArray[np.float64]:
    R, _ = cv2.Rodrigues(est.rvec)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = est.tvec
    return T


class ProbeTracker:
    """Marker-based probe tracker for one camera.

    Args:
        camera: The camera's intrinsics (and distortion).
        design: The marker on the probe.
        params: Detector settings.
        use_optical_flow: Follow the marker by optical flow when detection fails.
        use_prediction: First look for each feature where the predicted pose puts it
            (:func:`~radioguide.tracking.refine.features_near`), and detect only when that
            does not give a well-fitting pose.
    """

    def __init__(self, camera: PinholeCamera, design: MarkerDesign,
                 params: DetectorParams | None = None, use_optical_flow: bool = True,
                 use_prediction: bool = True) -> None:
        self.camera = camera
        self.design = design
        self.params = params or DetectorParams()
        self.use_optical_flow = use_optical_flow
        self.use_prediction = use_prediction
        self._last: PoseEstimate | None = None
        self._prev: PoseEstimate | None = None
        self._last_gray: NDArray[np.uint8] | None = None
        self._pose_times: tuple[float | None, float | None] = (None, None)  # prev, last

    @property
    def last_estimate(self) -> PoseEstimate | None:
        """The pose and correspondences of the last frame (None when lost)."""
        return self._last

    def reset(self) -> None:
        """Forget the previous frame (the next one is searched in full)."""
        self._last = None
        self._prev = None
        self._last_gray = None
        self._pose_times = (None, None)

    def _roi(self, *around: PoseEstimate | None) -> tuple[int, int, int, int] | None:
        """The search window: the marker's image at the given poses, with a margin."""
        poses = [e for e in around if e is not None]
        if not poses:
            return None
        pts = np.vstack([self._project_all(e) for e in poses])
        if len(pts) == 0:
            return None
        x0, y0 = pts.min(0)
        x1, y1 = pts.max(0)
        m = 0.6 * max(x1 - x0, y1 - y0) + 20
        return (int(x0 - m), int(y0 - m), int(x1 + m), int(y1 + m))

    def _project_all(self, est: PoseEstimate) -> NDArray[np.float64]:
        """The marker's lines, its axis ends and the faces the pose rests on, projected.

        (A face the pose does not rest on would only widen the search window.)
        """
        kinds = ["dot", "vertex", *sorted(set(est.kinds.tolist()) & set(FACE_KINDS))]
        ends = np.array([[0, 0, 0], [0, 0, -self.design.z_far_mm]], np.float64)
        model = np.vstack([*(self.design.points(k) for k in kinds), ends])
        proj, _ = cv2.projectPoints(model, est.rvec, est.tvec, self.camera.K, self.camera.dist)
        return proj.reshape(-1, 2)

    def _from_detections(self, det: Detections, rgb: NDArray[np.uint8]) -> PoseEstimate | None:
        """Identify and pose the lines; where that finds no confirmed pose, an end face."""
        if self.design.face_code and self.params.use_dots:
            # the lines on every dot first: a confirmed pose with no dot near either end face
            # in the image had no face ring to mislead it (the ring search costs ~10 ms)
            lines = self._from_lines(det, rgb)
            if (lines is not None and lines.stripe > _MIN_STRIPE
                    and not self._dots_near_faces(lines, det.dots)):
                return lines
        # near a line's end a face ring's dot would extend the line (at 114 degrees yaw, roll
        # 0.4, into a confirmed pose 8 mm off): the lines are identified without the ring
        pool, pool_sizes = det.ring_pool()
        rings = face_rings(pool, pool_sizes, self.design)
        ring = np.zeros(len(det.dots), bool)
        if rings and len(det.dots):  # the largest ring and its centre dot, among det.dots
            members = pool[np.concatenate(rings[0][:2])]
            ring = np.linalg.norm(det.dots[:, None] - members[None], axis=2).min(1) < 0.5
        side = replace(det, dots=det.dots[~ring], dot_sizes=det.dot_sizes[~ring])
        lines = self._from_lines(side, rgb)
        if ring.any() and (lines is None or lines.stripe <= _MIN_STRIPE):
            lines = self._from_lines(det, rgb)  # a "ring" of side dots, perhaps
        if (lines is not None and lines.stripe > _MIN_STRIPE) or not self.params.use_dots:
            return lines
        face = estimate_face_pose(self.camera, self.design, pool, rings, rgb)
        return face if face is not None else lines

    def _dots_near_faces(self, est: PoseEstimate, dots: NDArray[np.float64]) -> bool:
        """Whether a detected dot lies within a face ring and a row of either end face's centre.

        Both faces, projected with the pose: a labelling a ring's dot shifted by a row puts
        the face a row off, so its ring's dots are still within reach.
        """
        if len(dots) == 0:
            return False
        R, _ = cv2.Rodrigues(est.rvec)
        centres = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -self.design.body_length_mm]])
        cam_pts = centres @ R.T + est.tvec
        if np.any(cam_pts[:, 2] <= 0):
            return True
        px = self.camera.project(cam_pts)
        reach = (self.camera.K[0, 0] * (self.design.face_ring_mm + self.design.square_mm)
                 / cam_pts[:, 2])
        gap = np.linalg.norm(dots[None] - px[:, None], axis=2)
        return bool(np.any(gap <= reach[:, None]))

    def _from_lines(self, det: Detections, rgb: NDArray[np.uint8]) -> PoseEstimate | None:
        """The best pose of units of neighbouring lines, else of lines two apart, else of pairs.

        Pairs: a line and two features beside it (:func:`~radioguide.tracking.lines.
        units_beside_pairs`), kept only with the stripe clearly confirmed.
        """
        axis = axis_direction([det.dots, det.vertices])
        if axis is None:
            return None
        ref = np.vstack([det.dots, det.vertices]).mean(0)
        lines: list[FeatureLine] = (group_lines(det.dots, "dot", axis, ref)
                                    + group_lines(det.vertices, "vertex", axis, ref))
        # a "dot line" on top of a vertex line is the checker squares seen as blobs
        vert = [ln for ln in lines if ln.kind == "vertex"]
        lines = [ln for ln in lines if ln.kind == "vertex" or all(
            abs(ln.offset - v.offset) > 0.5 * _pitch(v) for v in vert)]
        if not lines:
            return None
        lines.sort(key=lambda ln: ln.offset)
        green_mask = _green_mask(det, rgb.shape[:2])
        units = sorted(zip(lines[:-1], lines[1:], strict=True),
                       key=lambda ab: -(len(ab[0].points) + len(ab[1].points)))
        posed = self._pose_units(units[:3], det, green_mask, rgb)
        if not any(e.stripe > _MIN_STRIPE for e in posed):
            # a spurious line between two true ones (the checker squares of a vertex line
            # washed out by glare, found as dots every other row) parts every true unit: try
            # the lines of one kind two apart across it
            skips = sorted(((a, b) for a, b in zip(lines[:-2], lines[2:], strict=True)
                            if a.kind == b.kind),
                           key=lambda ab: -(len(ab[0].points) + len(ab[1].points)))
            posed += self._pose_units(skips[:2], det, green_mask, rgb)
        if not any(e.stripe > _MIN_STRIPE for e in posed):
            units = units_beside_pairs(det.dots, det.vertices, axis, ref, lines, _LONG_LINE)
            posed += [e for e in self._pose_units(units, det, green_mask, rgb)
                      if e.stripe >= _PAIR_MIN_STRIPE]
        return _choose(posed)

    def _pose_units(self, units: list[tuple[FeatureLine, FeatureLine]], det: Detections,
                    green_mask: NDArray[np.bool_], rgb: NDArray[np.uint8]
                    ) -> list[PoseEstimate]:
        """The refined poses of units of two lines that fit and are supported, in order.

        A pose the stripe does not confirm is shifted by the rows whose front end the image
        shows, if one clearly does (:func:`~radioguide.tracking.tip_end.shift_by_tip_end`: the
        stripe under the jaws). The search ends at a pose that finds every feature it expects
        with its stripe confirmed.
        """
        posed: list[PoseEstimate] = []
        for a, b in units:
            est = estimate_unit_pose(self.camera, self.design, a, b, green_mask)
            if est is None:
                continue
            est = refine_pose(self.camera, self.design, est, det.dots, det.vertices)
            if est.reproj_err_px > 1.2:
                continue
            # refinement can carry a wrongly shifted labelling to the right pose: score it anew
            est.stripe = stripe_score(self.camera, self.design, est.rvec, est.tvec, green_mask)
            if est.stripe <= _MIN_STRIPE:
                est = shift_by_tip_end(self.camera, self.design, est, green_mask, rgb) or est
            # a pose that predicts many features that are not there is a wrong labelling; a
            # clearly confirmed stripe is independent evidence (features hidden by a grasper or
            # at the image border are predicted but missing; 0.4 rather than 0.5 keeps a far
            # probe behind the jaws, and changed no pose in 480 test poses)
            support = 0.4 if est.stripe >= 0.6 else 0.7
            expected = self._expected_visible(est)
            if len(est.image_points) < support * expected:
                continue
            posed.append(est)
            if (est.stripe >= 0.6 and est.reproj_err_px <= _CONFIDENT_ERR_PX
                    and len(est.image_points) >= expected):
                break  # every feature it expects found, the stripe confirmed: no other unit
        return posed

    def _predicted(self, time_s: float | None) -> PoseEstimate | None:
        """The last pose moved on by the last frame's motion (constant velocity).

        With frame times (``process(time_s=...)``) the motion is scaled to the time since the
        last pose (frames dropped by a live session that fell behind), at most five steps.
        """
        last, prev = self._last, self._prev
        if last is None or prev is None:
            return None
        steps = 1.0
        t_prev, t_last = self._pose_times
        if t_prev is not None and t_last is not None and time_s is not None and t_last > t_prev:
            steps = float(np.clip((time_s - t_last) / (t_last - t_prev), 0.0, 5.0))
        R_l, _ = cv2.Rodrigues(last.rvec)
        R_p, _ = cv2.Rodrigues(prev.rvec)
        step, _ = cv2.Rodrigues(R_l @ R_p.T)
        rvec, _ = cv2.Rodrigues(cv2.Rodrigues(steps * step)[0] @ R_l)
        tvec = last.tvec + steps * (last.tvec - prev.tvec)
        return PoseEstimate(rvec.reshape(3), tvec, last.image_points, last.model_points,
                            last.kinds, last.reproj_err_px, last.stripe)

    def _from_last_pose(self, det: Detections, starts: tuple[PoseEstimate | None, ...]
                        ) -> PoseEstimate | None:
        """Match detections to the model projected with each start pose in turn, refine.

        The starts are the predicted and the last pose, or a guide: the prediction (constant
        velocity) keeps the matches right when the probe moves more than a third of the
        feature pitch between frames.
        """
        for start in starts:
            if start is None:
                continue
            est = refine_pose(self.camera, self.design, start, det.dots, det.vertices)
            if (est is start or len(est.image_points) < 8
                    or len(est.image_points) < 0.6 * self._expected_visible(est)):
                continue
            return est
        return None

    def _from_prediction(self, rgb: NDArray[np.uint8], gray: NDArray[np.uint8],
                         start: PoseEstimate | None, guided: bool = False
                         ) -> PoseEstimate | None:
        """The features refined where a start pose puts them, posed; None unless it fits well.

        The quickest path (:func:`~radioguide.tracking.refine.features_near`): no detection.
        A pose from it that fits worse than ``_SUSPECT_ERR_PX``, that keeps fewer than
        ``_QUICK_KEEPS`` of the last frame's features (of the features expected, after a
        guide), that they fix loosely (a first-order spread above ``_QUICK_AXIS_SD_DEG`` or
        ``_QUICK_TIP_SD_MM``: a pose on two lines of features can tilt; not checked for a
        ``guided`` view, whose pose the stereo tracker refines on both views), or whose green
        stripe is not where the image has it (a pose slid by a row along the axis fits the
        features as well and, carried on by the predicted motion, would slide on), is left to
        the detector.
        """
        if not self.use_prediction or start is None:
            return None
        det = features_near(gray, self.camera, self.design, start.rvec, start.tvec,
                            self.params.use_dots, self.params.use_vertices)
        est = self._from_last_pose(det, (start,))
        if est is None or est.reproj_err_px > _SUSPECT_ERR_PX:
            return None
        # those of the last frame's features that it looks for (a guide from the other camera
        # has none of this one: those expected)
        last = self._last
        kept = (int(np.sum(facing_cosines(last.model_points, est.rvec, est.tvec) > MIN_FACING))
                if last is not None else self._expected_visible(est))
        if len(est.image_points) < _QUICK_KEEPS * kept:
            return None
        if not guided:  # a guided pose is refined on both views by the stereo tracker
            axis_sd, tip_sd = pose_spread(self.camera, est)
            if axis_sd > _QUICK_AXIS_SD_DEG or tip_sd > _QUICK_TIP_SD_MM:
                return None
        est.stripe = stripe_score(self.camera, self.design, est.rvec, est.tvec,
                                  green_mask(rgb, stripe_box(self.camera, self.design, est.rvec,
                                                       est.tvec), self.params))
        return est if est.stripe > _MIN_STRIPE else None

    def _expected_visible(self, est: PoseEstimate) -> int:
        """Features the pose says face the camera well, in the image.

        Well: a facing cosine of at least 0.7 times the best feature's (0.7 when that one faces
        the camera squarely; less in an oblique view). Only the patterns the detector looks for
        count.
        """
        R, _ = cv2.Rodrigues(est.rvec)
        kinds = [k for k, on in (("dot", self.params.use_dots),
                                 ("vertex", self.params.use_vertices)) if on]
        model = np.vstack([self.design.points(k) for k in kinds]) if kinds else np.zeros((0, 3))
        cosines = facing_cosines(model, est.rvec, est.tvec)
        # in an oblique view no feature faces the camera squarely: relative to the best one
        facing = cosines > 0.7 * max(float(cosines.max(initial=0.0)), 0.5)
        inside = self.camera.in_image(self.camera.project(model @ R.T + est.tvec))
        return int(np.sum(facing & inside))

    def _followed(self, gray: NDArray[np.uint8]) -> PoseEstimate | None:
        """The last frame's features followed by optical flow, posed (None: off or lost)."""
        if not self.use_optical_flow:
            return None
        return follow_features(self.camera, self.design, self._last, self._last_gray, gray)

    def _from_flow_start(self, flow: PoseEstimate | None, det: Detections,
                         shape: tuple[int, int]) -> PoseEstimate | None:
        """The last features followed by optical flow, as the start of the fast path.

        The probe moved farther than the prediction foresaw (it sped up, or frames were
        dropped): the followed pose is refined on the detections and its stripe checked anew
        (a feature followed onto its neighbour would shift the labels by a row).
        """
        if flow is None:
            return None
        est = self._from_last_pose(det, (flow,))
        if est is None:
            return None
        est.stripe = stripe_score(self.camera, self.design, est.rvec, est.tvec,
                                  _green_mask(det, shape))
        return est if est.stripe > _MIN_STRIPE else None

    def _estimate(self, rgb: NDArray[np.uint8], gray: NDArray[np.uint8],
                  guide: PoseEstimate | None = None, time_s: float | None = None
                  ) -> tuple[PoseEstimate | None, str]:
        """Detection (fast path, then full frame), else optical flow; ``(pose, how)``."""
        starts = (guide,) if guide is not None else (self._predicted(time_s), self._last)
        est = self._from_prediction(rgb, gray, starts[0], guide is not None)
        if est is not None:
            return est, "detection"
        # the last features followed by optical flow (once a frame: the fallbacks reuse it)
        flow = self._followed(gray) if guide is None else None
        est = self._from_prediction(rgb, gray, flow)
        if est is not None:
            return est, "detection"
        roi = self._roi(*starts)
        det = detect_features(rgb, roi, self.params)
        est = self._from_last_pose(det, starts) if starts[-1] is not None else None
        unconfirmed = None  # a pose the stripe does not confirm: kept if nothing else fits
        if est is not None:
            stripe = stripe_score(self.camera, self.design, est.rvec, est.tvec,
                                  _green_mask(det, gray.shape[:2]))
            if stripe <= _MIN_STRIPE:  # slid by rows along the axis, or the stripe hidden
                unconfirmed, est = est, None
        if est is None:
            est = self._from_flow_start(flow, det, gray.shape[:2])
        if est is None or est.reproj_err_px > _SUSPECT_ERR_PX:
            fresh = self._from_detections(det, rgb)
            if fresh is not None and (est is None or fresh.reproj_err_px < est.reproj_err_px):
                est = fresh
        if est is None and roi is not None and unconfirmed is None:  # search the whole frame
            est = self._from_detections(detect_features(rgb, None, self.params), rgb)
        if est is None:
            est = unconfirmed
        est = self._confirmed(est) or self._from_blurred(rgb)
        if est is not None:
            return est, "detection"
        if flow is None and guide is not None:
            flow = self._followed(gray)
        if flow is not None and flow.reproj_err_px < 2.0:
            return flow, "optical_flow"
        return None, "none"

    @staticmethod
    def _confirmed(est: PoseEstimate | None) -> PoseEstimate | None:
        """The pose if it fits and its stripe confirms it, else None."""
        if est is not None and est.reproj_err_px < 2.0 and est.stripe > _MIN_STRIPE:
            return est
        return None

    def _from_blurred(self, rgb: NDArray[np.uint8]) -> PoseEstimate | None:
        """A confirmed pose from a blurred marker, when nothing else gave one.

        Two ways, and the better fit of them: the whole frame again with the wide ChESS ring
        (:attr:`~radioguide.tracking.detect.DetectorParams.wide_chess_radii`; defocus, the
        printer's blur), and the marker's region with a motion streak taken off
        (:meth:`_from_deblurred`). On a streaked view the wide ring alone finds poses too, but
        on features smeared off their place: 1.2-1.8 mm off where the streak's removal gave
        0.3-0.8 mm (three phantom views at 60-120 mm).
        """
        boxes = marker_boxes(rgb, self.params)
        if boxes is None:  # no white region with a printed pattern: nothing to restore
            return None
        wide = (replace(self.params, chess_radii=self.params.wide_chess_radii)
                if self.params.wide_chess_radii and self.params.use_vertices else None)
        found = [self._from_deblurred(rgb, boxes, wide)]
        if wide is not None:
            found.append(self._confirmed(self._from_detections(detect_features(rgb, None, wide),
                                                               rgb)))
        posed = [e for e in found if e is not None]
        return min(posed, key=lambda e: e.reproj_err_px) if posed else None

    def _from_deblurred(self, rgb: NDArray[np.uint8],
                        boxes: tuple[tuple[int, int, int, int], tuple[int, int, int, int]],
                        wide: DetectorParams | None) -> PoseEstimate | None:
        """A confirmed pose from the marker's region with its motion streak taken off.

        A probe moving at 100 mm/s smears each feature by two thirds of a checker square over a
        12 ms exposure: the ChESS ring and the blob detector no longer see vertices and dots.
        The streak is found in the cepstrum of the marker's pattern and removed by
        Richardson-Lucy (:mod:`radioguide.utils.deblur`); the features are then detected as in
        a sharp image (with the small ring, then the wide one), where they are, since a streak
        is symmetric about its centre. If that poses nothing, a streak 0.8 times as long is
        tried (``_STREAK_SCALES``), its pose kept only with the stripe at 0.6 or more and 80 %
        of the features it expects found.

        Args:
            rgb: The image.
            boxes: The marker's region and its pattern (:func:`marker_boxes`).
            wide: Detector settings with the wide ring (None: the small ring only).
        """
        h, w = rgb.shape[:2]

        def padded(box: tuple[int, int, int, int], pad: int) -> tuple[int, int, int, int]:
            return (max(0, box[0] - pad), max(0, box[1] - pad), min(w, box[2] + pad),
                    min(h, box[3] + pad))

        x0, y0, x1, y1 = padded(boxes[1], 10)
        region = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2GRAY)
        blur = estimate_line_blur(srgb_to_linear(region))
        if blur is None or blur.length_px < _MIN_STREAK_PX or blur.depth < _MIN_STREAK_DEPTH:
            return None
        # the region about the pattern: the stripe beside it, the features' streaks beyond it
        # (not all of a region that took in the tissue under glare or overexposure)
        reach = 10 + int(blur.length_px)
        around = padded(boxes[1], reach + int(0.3 * max(boxes[1][2] - boxes[1][0],
                                                        boxes[1][3] - boxes[1][1])))
        region_box = padded(boxes[0], reach)
        roi = (max(region_box[0], around[0]), max(region_box[1], around[1]),
               min(region_box[2], around[2]), min(region_box[3], around[3]))
        for scale in _STREAK_SCALES:
            sharp = deblur_region(rgb, roi, replace(blur, length_px=scale * blur.length_px))
            for params in (self.params, wide):
                if params is None:
                    continue
                est = self._confirmed(self._from_detections(detect_features(sharp, roi, params),
                                                            sharp))
                if est is not None and (scale == 1.0 or (
                        est.stripe >= 0.6
                        and len(est.image_points) >= 0.8 * self._expected_visible(est))):
                    return est
        return None

    def process(self, rgb: NDArray[np.uint8], guide_T: NDArray[np.float64] | None = None,
                time_s: float | None = None) -> TrackResult:
        """Track the probe in one frame.

        Args:
            rgb: (H, W, 3) uint8 RGB image of the camera the tracker was made for.
            guide_T: Optional (4, 4) pose of the probe in this camera to search around in
                place of the tracker's own last pose (e.g. the other camera's pose of the same
                instant, carried into this one).
            time_s: The frame's time, s: the motion from the last frames is then predicted
                over the time since (frames dropped in between); None: one frame.

        Returns:
            The result; never raises on image content (blur, glare, no probe).
        """
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        guide = None
        if guide_T is not None and np.all(np.isfinite(guide_T)):
            rvec, _ = cv2.Rodrigues(np.ascontiguousarray(guide_T[:3, :3]))
            guide = PoseEstimate(rvec.reshape(3), guide_T[:3, 3].astype(np.float64),
                                 np.zeros((0, 2)), np.zeros((0, 3)), np.zeros(0, dtype="<U6"),
                                 0.0, 1.0)
        try:
            est, how = self._estimate(rgb, gray, guide, time_s)
        except (cv2.error, np.linalg.LinAlgError):  # degenerate geometry: report a lost probe
            est, how = None, "none"
        if est is None:
            self.reset()
            return TrackResult(detected=False, tracked_by="none")
        self._prev, self._last, self._last_gray = self._last, est, gray
        self._pose_times = (self._pose_times[1], time_s)
        n = len(est.image_points)
        # how loosely the features fix the tip counts too: far off, two lines of features leave
        # the depth and the tilt loose, and a slight blur then moves the pose by millimetres
        _, tip_sd = pose_spread(self.camera, est)
        quality = float(np.clip(n / 20.0, 0, 1) * np.exp(-est.reproj_err_px / 1.5)
                        * (0.5 + 0.5 * np.clip(est.stripe, 0, 1))
                        / (1.0 + (tip_sd / _TIP_SD_SCALE_MM) ** 2))
        return TrackResult(detected=True, tracked_by=how, T_cam_probe=_to_T(est),
                           reproj_err_px=est.reproj_err_px, pattern=_pattern(est.kinds),
                           n_features=n, quality=quality, image_points=est.image_points)
