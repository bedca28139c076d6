"""Track the probe frame by frame: detect, identify and pose the marker, or follow it.

Per frame: look for each feature where the predicted pose puts it (the quickest path), else
detect near the last pose (fast path) or in the whole image (when lost) and label and pose the
features anew (:mod:`radioguide.tracking.identify`). When that fails, the last frame's
identified features are followed with pyramidal Lucas-Kanade (J.-Y. Bouguet, "Pyramidal
implementation of the affine Lucas Kanade feature tracker", 2001) with a forward-backward check,
and posed again. A probe that cannot be found is a result: ``detected`` False, NaN pose.
"""

from __future__ import annotations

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
)
from radioguide.tracking.flow import follow_features
from radioguide.tracking.identify import MIN_STRIPE, MarkerPoser, stripe_pixels
from radioguide.tracking.pose import (
    PoseEstimate,
    facing_cosines,
    pose_spread,
    refine_pose,
    stripe_box,
    stripe_score,
)
from radioguide.tracking.refine import MIN_FACING, features_near
from radioguide.tracking.result import TrackResult

__all__ = ["ProbeTracker"]

# the quickest path (_from_prediction) keeps a pose only if it has most of the last frame's
# features and they fix it well (first-order spread: a pose on two lines of features can tilt)
_QUICK_KEEPS = 0.9
_QUICK_AXIS_SD_DEG = 0.5
_QUICK_TIP_SD_MM = 0.3
# a pose followed from the last frame that fits worse than this is checked against a fresh
# identification (good fits are 0.2-0.4 px; a followed pose that slid into the wrong one of two
# near-planar solutions fitted at 0.7-2 px and stayed there for tens of frames in the demo)
_SUSPECT_ERR_PX = 0.45
# a pose whose tip the features fix to this first-order standard deviation gets half the quality
# (clean phantom views: 0.02-0.16 mm at 50-100 mm, 0.07-0.38 at 100-150, 0.24-1.17 at 150-220;
# there a 2.5 px blur moved poses by 3-8 mm at spreads of 0.9-2.2 mm)
_TIP_SD_SCALE_MM = 1.0


def _pattern(kinds: NDArray[np.str_]) -> str:
    has_d = bool(np.any(np.char.endswith(kinds.astype(str), "dot")))
    has_v = bool(np.any(kinds == "vertex"))
    return "both" if has_d and has_v else ("dots" if has_d else ("vertices" if has_v else "none"))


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
        self._poser = MarkerPoser(camera, design, params)  # a frame posed anew, no history
        self.camera, self.design, self.params = camera, design, self._poser.params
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
                    or len(est.image_points) < 0.6 * self._poser.expected_visible(est)):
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
                if last is not None else self._poser.expected_visible(est))
        if len(est.image_points) < _QUICK_KEEPS * kept:
            return None
        if not guided:  # a guided pose is refined on both views by the stereo tracker
            axis_sd, tip_sd = pose_spread(self.camera, est)
            if axis_sd > _QUICK_AXIS_SD_DEG or tip_sd > _QUICK_TIP_SD_MM:
                return None
        est.stripe = stripe_score(self.camera, self.design, est.rvec, est.tvec,
                                  green_mask(rgb, stripe_box(self.camera, self.design, est.rvec,
                                                       est.tvec), self.params))
        return est if est.stripe > MIN_STRIPE else None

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
                                  stripe_pixels(det, shape))
        return est if est.stripe > MIN_STRIPE else None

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
                                  stripe_pixels(det, gray.shape[:2]))
            if stripe <= MIN_STRIPE:  # slid by rows along the axis, or the stripe hidden
                unconfirmed, est = est, None
        if est is None:
            est = self._from_flow_start(flow, det, gray.shape[:2])
        if est is None or est.reproj_err_px > _SUSPECT_ERR_PX:
            fresh = self._poser.from_detections(det, rgb)
            if fresh is not None and (est is None or fresh.reproj_err_px < est.reproj_err_px):
                est = fresh
        if est is None and roi is not None and unconfirmed is None:  # search the whole frame
            est = self._poser.from_detections(detect_features(rgb, None, self.params), rgb)
        if est is None:
            est = unconfirmed
        est = self._poser.confirmed(est) or self._poser.from_blurred(rgb)
        if est is not None:
            return est, "detection"
        if flow is None and guide is not None:
            flow = self._followed(gray)
        if flow is not None and flow.reproj_err_px < 2.0:
            return flow, "optical_flow"
        return None, "none"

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
