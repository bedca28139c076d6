"""Stereo tracking: track in both views and refine one pose on both views' features.

The right view constrains the depth along the left camera's viewing ray, which one view
measures least well, and the tilt of the axis when only two marker lines are in view (their
features are nearly coplanar). The left view is tracked first (:class:`ProbeTracker`); when its
pose leaves the axis or the tip loosely fixed (first-order spread above ``axis_spread_deg`` or
``tip_spread_mm``, :func:`~radioguide.tracking.pose.pose_spread`), the right view is tracked
around the left pose carried into the right camera (or on its own when the left view lost the
probe), its roll label is turned to the left's (the marker's symmetry leaves the labels free by
a multiple of 90 degrees; a face ring leaves the roll free altogether, and the labels are turned
by the two poses' own difference), and a Levenberg-Marquardt fit (``scipy.optimize.least_squares``)
minimises the reprojection error in both images.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import make_transform, rotation_angle, rotation_z
from radioguide.geometry.stereo import StereoRig
from radioguide.marker.design import FACE_KINDS, MarkerDesign
from radioguide.tracking.detect import DetectorParams
from radioguide.tracking.pose import pose_spread
from radioguide.tracking.result import TrackResult
from radioguide.tracking.tracker import ProbeTracker

__all__ = ["MarkerTracker", "StereoProbeTracker"]


class StereoProbeTracker:
    """Track the probe in a calibrated stereo pair; poses are in the left camera frame.

    Args:
        rig: The stereo rig.
        design: The marker.
        params: Detector settings.
        use_optical_flow: Optical-flow fallback in each view.
        axis_spread_deg: The right view is used when the left pose's axis spread exceeds
            this (1 degree moves the sensing point 25 mm away by about 0.44 mm); 0: always.
        tip_spread_mm: Likewise for the tip's spread.
    """

    def __init__(self, rig: StereoRig, design: MarkerDesign, params: DetectorParams | None = None,
                 use_optical_flow: bool = True, axis_spread_deg: float = 1.0,
                 tip_spread_mm: float = 0.5) -> None:
        self.rig = rig
        self.axis_spread_deg = float(axis_spread_deg)
        self.tip_spread_mm = float(tip_spread_mm)
        self.left = ProbeTracker(rig.left, design, params, use_optical_flow)
        self.right = ProbeTracker(rig.right, design, params, use_optical_flow)
        self.symmetry = design.n_lines // 2

    def process(self, left_rgb: NDArray[np.uint8], right_rgb: NDArray[np.uint8],
                time_s: float | None = None) -> TrackResult:
        """Track one stereo frame (``time_s``: its time, s, as :meth:`ProbeTracker.process`).

        Returns:
            The left-frame result; ``n_features`` counts both views' features when both are used.
        """
        res_l = self.left.process(left_rgb, time_s=time_s)
        est_l = self.left.last_estimate
        if res_l.detected and est_l is not None:
            axis_sd, tip_sd = pose_spread(self.rig.left, est_l)
            if axis_sd <= self.axis_spread_deg and tip_sd <= self.tip_spread_mm:
                self.right.reset()  # its last pose would be stale when next needed
                return res_l
            res_r = self.right.process(right_rgb, self.rig.T_right_left @ res_l.T_cam_probe,
                                       time_s)
        else:
            res_r = self.right.process(right_rgb, time_s=time_s)
        if not res_r.detected:
            return res_l
        T_l_r = self.rig.T_left_right
        T_from_right = T_l_r @ res_r.T_cam_probe
        if not res_l.detected:
            return TrackResult(detected=True, tracked_by=res_r.tracked_by, T_cam_probe=T_from_right,
                               reproj_err_px=res_r.reproj_err_px, pattern=res_r.pattern,
                               n_features=res_r.n_features, quality=res_r.quality)
        est_r = self.right.last_estimate
        if est_l is None or est_r is None:
            return res_l
        if np.isin(np.concatenate([est_l.kinds, est_r.kinds]), FACE_KINDS).any():
            # a face ring fixes no roll: the right's labels turned by the views' own difference
            R_rel = res_l.T_cam_probe[:3, :3].T @ T_from_right[:3, :3]
            turn = rotation_z(float(np.arctan2(R_rel[1, 0], R_rel[0, 0])))
        else:
            k = self._roll_steps(res_l.T_cam_probe, T_from_right)
            turn = rotation_z(-2 * np.pi * k / self.symmetry)
        model_r = est_r.model_points @ turn.T
        T = self._refine(res_l.T_cam_probe, est_l.model_points, est_l.image_points, model_r,
                         est_r.image_points)
        if T is None:
            return res_l
        err = self._rms(T, est_l.model_points, est_l.image_points, model_r, est_r.image_points)
        return TrackResult(detected=True, tracked_by=res_l.tracked_by, T_cam_probe=T,
                           reproj_err_px=err, pattern=res_l.pattern,
                           n_features=res_l.n_features + res_r.n_features,
                           quality=max(res_l.quality, res_r.quality),
                           image_points=res_l.image_points)

    def _roll_steps(self, T_left: NDArray, T_right_in_left: NDArray) -> int:
        best, best_angle = 0, np.inf
        for k in range(self.symmetry):
            R = T_right_in_left[:3, :3] @ rotation_z(2 * np.pi * k / self.symmetry)
            ang = rotation_angle(R.T @ T_left[:3, :3])
            if ang < best_angle:
                best, best_angle = k, ang
        return best

    def _residuals(self, x: NDArray, ml: NDArray, ql: NDArray, mr: NDArray, qr: NDArray
                   ) -> NDArray:
        R, _ = cv2.Rodrigues(x[:3])
        T = make_transform(R, x[3:])
        T_r = self.rig.T_right_left @ T
        pl, _ = cv2.projectPoints(ml, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], self.rig.left.K,
                                  self.rig.left.dist)
        pr, _ = cv2.projectPoints(mr, cv2.Rodrigues(T_r[:3, :3])[0], T_r[:3, 3],
                                  self.rig.right.K, self.rig.right.dist)
        return np.concatenate([(pl.reshape(-1, 2) - ql).ravel(), (pr.reshape(-1, 2) - qr).ravel()])

    def _refine(self, T0: NDArray, ml: NDArray, ql: NDArray, mr: NDArray, qr: NDArray
                ) -> NDArray | None:
        x0 = np.concatenate([cv2.Rodrigues(T0[:3, :3])[0].ravel(), T0[:3, 3]])
        sol = least_squares(self._residuals, x0, args=(ml, ql, mr, qr), method="lm")
        if not sol.success or not np.all(np.isfinite(sol.x)) or sol.x[5] <= 0:
            return None
        R, _ = cv2.Rodrigues(sol.x[:3])
        return make_transform(R, sol.x[3:])

    def _rms(self, T: NDArray, ml: NDArray, ql: NDArray, mr: NDArray, qr: NDArray) -> float:
        x = np.concatenate([cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3]])
        r = self._residuals(x, ml, ql, mr, qr).reshape(-1, 2)
        return float(np.sqrt(np.mean(np.sum(r**2, axis=1))))


class MarkerTracker:
    """The marker-based tracker of a session.

    Mono frames on the left view; stereo frames refined in both views
    (:class:`StereoProbeTracker`) when ``use_right`` is set.

    Args:
        rig: The stereo calibration (its left camera for mono frames), or one camera.
        design: The marker on the probe.
        use_right: Use the right image when a frame has one (and a rig is given).
        T_marker_probe: (4, 4) the probe's frame in the marker's, from ``calibrate probe``
            (None: the marker's frame is the probe's). The poses answered are the probe's.
    """

    def __init__(self, rig: StereoRig | PinholeCamera, design: MarkerDesign,
                 use_right: bool = True, T_marker_probe: NDArray[np.float64] | None = None
                 ) -> None:
        self.mono = ProbeTracker(rig.left if isinstance(rig, StereoRig) else rig, design)
        self.stereo = StereoProbeTracker(rig, design) if isinstance(rig, StereoRig) else None
        self.use_right = use_right and self.stereo is not None
        self.T_marker_probe = (None if T_marker_probe is None
                               or np.array_equal(T_marker_probe, np.eye(4)) else T_marker_probe)

    def process(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None = None,
                time_s: float | None = None) -> TrackResult:
        """The probe in this frame (``time_s``: its time, s, for motion across dropped frames)."""
        if right is not None and self.use_right and self.stereo is not None:
            res = self.stereo.process(left, right, time_s)
        else:
            res = self.mono.process(left, time_s=time_s)
        return res if self.T_marker_probe is None else res.in_probe_frame(self.T_marker_probe)
