"""Pose the marker in one frame from its detected features, with no history.

The features are grouped into lines; every unit of two neighbouring lines is labelled and posed
(:mod:`radioguide.tracking.pose`), and the best kept after refinement on all features; where no
line pose is confirmed, an end face's ring (:mod:`radioguide.tracking.face`), and where neither
gives one, the units again at every row shift. A blurred marker is tried again with a wide
ChESS ring and with its motion streak taken off. The tracker
(:mod:`radioguide.tracking.tracker`) calls this when the fast path and the last pose fail.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.marker.design import MarkerDesign
from radioguide.tracking.detect import (
    Detections,
    DetectorParams,
    detect_features,
    marker_boxes,
)
from radioguide.tracking.face import estimate_face_pose, face_rings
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
    refine_pose,
    stripe_score,
)
from radioguide.tracking.tip_end import shift_by_tip_end
from radioguide.utils.deblur import deblur_region, estimate_line_blur
from radioguide.utils.srgb import srgb_to_linear

__all__ = ["MIN_STRIPE", "MarkerPoser", "stripe_pixels"]

MIN_STRIPE = 0.2  # stripe score a detected pose needs (see pose.stripe_score)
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
_LONG_LINE = 5  # features a line needs to be posed with a neighbour of two
# such a pose rests on two features across: its stripe must confirm it clearly (a far streaked
# view gave one 27 mm off with a stripe score of 0.22; the true ones seen scored 0.64-1)
_PAIR_MIN_STRIPE = 0.5
# a unit posed at every row shift, when no other unit gave a confirmed pose: the stripe must
# confirm it clearly
_EVERY_SHIFT_MIN_STRIPE = 0.6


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
    confirmed = [e for e in posed if e.stripe > MIN_STRIPE]
    if confirmed:
        best_confirmed = max(confirmed, key=key)
        if 1.5 * len(best_confirmed.image_points) >= len(best.image_points):
            return best_confirmed
    return best


def stripe_pixels(det: Detections, shape: tuple[int, int]) -> NDArray[np.bool_]:
    """(H, W) the detected stripe pixels."""
    mask = np.zeros(shape, bool)
    g = det.green.astype(int)
    mask[g[:, 1], g[:, 0]] = True
    return mask


class MarkerPoser:
    """Pose the marker in one image from its features (no previous frame).

    Args:
        camera: The camera's intrinsics (and distortion).
        design: The marker on the probe.
        params: Detector settings.
    """

    def __init__(self, camera: PinholeCamera, design: MarkerDesign,
                 params: DetectorParams | None = None) -> None:
        self.camera = camera
        self.design = design
        self.params = params or DetectorParams()

    def from_detections(self, det: Detections, rgb: NDArray[np.uint8]) -> PoseEstimate | None:
        """Identify and pose the lines; where that finds no confirmed pose, an end face.

        Args:
            det: The features detected in the image.
            rgb: (H, W, 3) uint8 RGB image they were found in (the stripe, the front end and
                the faces' surroundings are looked at there).

        Returns:
            The pose (its ``stripe`` the stripe's or the face evidence's score; a pose the
            stripe does not confirm when nothing better was found), or None.
        """
        if self.design.face_code and self.params.use_dots:
            # the lines on every dot first: a confirmed pose with no dot near either end face
            # in the image had no face ring to mislead it (the ring search costs ~10 ms)
            lines = self.from_lines(det, rgb)
            if (lines is not None and lines.stripe > MIN_STRIPE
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
        lines = self.from_lines(side, rgb)
        if ring.any() and (lines is None or lines.stripe <= MIN_STRIPE):
            lines = self.from_lines(det, rgb)  # a "ring" of side dots, perhaps
        if (lines is not None and lines.stripe > MIN_STRIPE) or not self.params.use_dots:
            return lines
        face = estimate_face_pose(self.camera, self.design, pool, rings, rgb)
        if face is not None:
            return face
        # the homography's test of the row shifts can drop the right one (a far view under
        # glare: a vertex line of four, one washed out to a stray): every shift
        return self.from_lines(side, rgb, every_shift=True) or lines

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

    def from_lines(self, det: Detections, rgb: NDArray[np.uint8], every_shift: bool = False
                   ) -> PoseEstimate | None:
        """The best pose of units of neighbouring lines, else of lines two apart, else of pairs.

        Pairs: a line and two features beside it (:func:`~radioguide.tracking.lines.
        units_beside_pairs`), kept only with the stripe clearly confirmed.

        Args:
            det: The features detected in the image.
            rgb: (H, W, 3) uint8 RGB image they were found in.
            every_shift: Only the units of neighbouring lines, posed at every row shift of
                their second line (:func:`~radioguide.tracking.pose.estimate_unit_pose`),
                each pose kept only with the stripe clearly confirmed.

        Returns:
            The best-supported pose (see :func:`_choose`), or None.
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
        green_mask = stripe_pixels(det, rgb.shape[:2])
        units = sorted(zip(lines[:-1], lines[1:], strict=True),
                       key=lambda ab: -(len(ab[0].points) + len(ab[1].points)))
        if every_shift:
            return _choose([e for e in self._pose_units(units[:3], det, green_mask, rgb, True)
                            if e.stripe >= _EVERY_SHIFT_MIN_STRIPE])
        posed = self._pose_units(units[:3], det, green_mask, rgb)
        if not any(e.stripe > MIN_STRIPE for e in posed):
            # a spurious line between two true ones (the checker squares of a vertex line
            # washed out by glare, found as dots every other row) parts every true unit: try
            # the lines of one kind two apart across it
            skips = sorted(((a, b) for a, b in zip(lines[:-2], lines[2:], strict=True)
                            if a.kind == b.kind),
                           key=lambda ab: -(len(ab[0].points) + len(ab[1].points)))
            posed += self._pose_units(skips[:2], det, green_mask, rgb)
        if not any(e.stripe > MIN_STRIPE for e in posed):
            pairs = units_beside_pairs(det.dots, det.vertices, axis, ref, lines, _LONG_LINE)
            posed += [e for e in self._pose_units(pairs, det, green_mask, rgb)
                      if e.stripe >= _PAIR_MIN_STRIPE]
        return _choose(posed)

    def _pose_units(self, units: list[tuple[FeatureLine, FeatureLine]], det: Detections,
                    green_mask: NDArray[np.bool_], rgb: NDArray[np.uint8],
                    every_shift: bool = False) -> list[PoseEstimate]:
        """The refined poses of units of two lines that fit and are supported, in order.

        A pose the stripe does not confirm is shifted by the rows whose front end the image
        shows, if one clearly does (:func:`~radioguide.tracking.tip_end.shift_by_tip_end`: the
        stripe under the jaws). The search ends at a pose that finds every feature it expects
        with its stripe confirmed. ``every_shift``: every row shift of a unit's second line is
        posed (:func:`~radioguide.tracking.pose.estimate_unit_pose`).
        """
        posed: list[PoseEstimate] = []
        for a, b in units:
            est = estimate_unit_pose(self.camera, self.design, a, b, green_mask, every_shift)
            if est is None:
                continue
            est = refine_pose(self.camera, self.design, est, det.dots, det.vertices)
            if est.reproj_err_px > 1.2:
                continue
            # refinement can carry a wrongly shifted labelling to the right pose: score it anew
            est.stripe = stripe_score(self.camera, self.design, est.rvec, est.tvec, green_mask)
            if est.stripe <= MIN_STRIPE:
                est = shift_by_tip_end(self.camera, self.design, est, green_mask, rgb) or est
            # a pose that predicts many features that are not there is a wrong labelling; a
            # clearly confirmed stripe is independent evidence (features hidden by a grasper or
            # at the image border are predicted but missing; 0.4 rather than 0.5 keeps a far
            # probe behind the jaws, and changed no pose in 480 test poses)
            support = 0.4 if est.stripe >= 0.6 else 0.7
            expected = self.expected_visible(est)
            if len(est.image_points) < support * expected:
                continue
            posed.append(est)
            if (est.stripe >= 0.6 and est.reproj_err_px <= _CONFIDENT_ERR_PX
                    and len(est.image_points) >= expected):
                break  # every feature it expects found, the stripe confirmed: no other unit
        return posed

    def expected_visible(self, est: PoseEstimate) -> int:
        """Features the pose says face the camera well, in the image.

        Well: a facing cosine of at least 0.7 times the best feature's (0.7 when that one faces
        the camera squarely; less in an oblique view). Only the patterns the detector looks for
        count.

        Args:
            est: The pose.

        Returns:
            How many features it expects to be seen.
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

    @staticmethod
    def confirmed(est: PoseEstimate | None) -> PoseEstimate | None:
        """The pose if it fits and its stripe confirms it, else None."""
        if est is not None and est.reproj_err_px < 2.0 and est.stripe > MIN_STRIPE:
            return est
        return None

    def from_blurred(self, rgb: NDArray[np.uint8]) -> PoseEstimate | None:
        """A confirmed pose from a blurred marker (None: none), when nothing else gave one.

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
            found.append(self.confirmed(self.from_detections(detect_features(rgb, None, wide),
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
        # that region and a margin of 10 px and one streak: Richardson-Lucy spoils the edge of
        # the window it restores, and a dot or the white about a vertex cut there is lost (a
        # far view at 204 mm: no pose in the region alone, 0.2-1.0 mm with 10-50 px more)
        window = padded(roi, reach)
        for scale in _STREAK_SCALES:
            sharp = deblur_region(rgb, window, replace(blur, length_px=scale * blur.length_px))
            for params in (self.params, wide):
                if params is None:
                    continue
                est = self.confirmed(self.from_detections(
                    detect_features(sharp, window, params), sharp))
                if est is not None and (scale == 1.0 or (
                        est.stripe >= 0.6
                        and len(est.image_points) >= 0.8 * self.expected_visible(est))):
                    return est
        return None
