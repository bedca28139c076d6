"""Camera calibration from screened board views: one camera, or a stereo pair.

Zhang's method as OpenCV implements it (``cv2.calibrateCameraExtended``; Z. Zhang, "A flexible
new technique for camera calibration", IEEE TPAMI 22(11), 2000), with the five-coefficient
Brown-Conrady distortion ``k1 k2 p1 p2 k3``. Views whose reprojection error stands out (above
three times the median and 1 px) are dropped and the calibration is repeated once. A stereo
pair is calibrated camera by camera, then ``cv2.stereoCalibrateExtended`` finds ``R, T`` with
the intrinsics held fixed, from the pairs where both cameras' views were kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.calibration.board import CalibrationBoard
from radioguide.calibration.views import ScreenedView
from radioguide.errors import CalibrationError
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.stereo import StereoRig

__all__ = ["MIN_VIEWS", "MonoCalibration", "StereoCalibration", "calibrate_mono",
           "calibrate_stereo", "corner_coverage"]

MIN_VIEWS = 6
_MIN_PAIR_CORNERS = 6
_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)


@dataclass(frozen=True)
class MonoCalibration:
    """One camera's calibration.

    Attributes:
        camera: The intrinsics and distortion.
        rms_px: RMS reprojection error over the views used, px.
        views: Every view with its verdict and, where used, its RMS error (px).
        T_cam_board: (4, 4) board pose of each used view, in the order of ``views``.
    """

    camera: PinholeCamera
    rms_px: float
    views: list[ScreenedView]
    T_cam_board: list[NDArray[np.float64]]

    @property
    def n_used(self) -> int:
        """Number of views the calibration used."""
        return sum(v.used for v in self.views)


@dataclass(frozen=True)
class StereoCalibration:
    """A stereo pair's calibration.

    Attributes:
        rig: The rig (``R, T`` left to right, T in mm).
        rms_px: RMS reprojection error of the stereo fit over both cameras, px.
        left: The left camera's calibration.
        right: The right camera's calibration.
        pairs: Names of the left views of the pairs the stereo fit used.
        pair_errors_px: (N, 2) RMS error of each of those pairs in the left and right image.
    """

    rig: StereoRig
    rms_px: float
    left: MonoCalibration
    right: MonoCalibration
    pairs: list[str]
    pair_errors_px: NDArray[np.float64]


def _points(board: CalibrationBoard, view: ScreenedView
            ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    assert view.detection is not None
    obj = board.object_points(view.detection.ids).astype(np.float32)
    return obj.reshape(-1, 1, 3), view.detection.corners_px.astype(np.float32).reshape(-1, 1, 2)


def _too_few(views: list[ScreenedView], what: str) -> CalibrationError:
    reasons: dict[str, int] = {}
    for v in views:
        if not v.used:
            key = v.rejected.split(" (")[0].split(" of ")[0]
            reasons[key] = reasons.get(key, 0) + 1
    detail = ", ".join(f"{n} {k}" for k, n in sorted(reasons.items(), key=lambda kv: -kv[1]))
    used = sum(v.used for v in views)
    return CalibrationError(f"{what}: {used} usable views of {len(views)}, at least {MIN_VIEWS} "
                            f"needed" + (f" ({detail})" if detail else ""))


def calibrate_mono(board: CalibrationBoard, views: list[ScreenedView],
                   image_size: tuple[int, int], what: str = "camera") -> MonoCalibration:
    """Calibrate one camera from its screened views.

    Args:
        board: The board.
        views: :func:`~radioguide.calibration.views.screen_views` output; changed in place
            (reprojection outliers are rejected, each used view gets its error).
        image_size: ``(width, height)``.
        what: The camera's name in errors.

    Returns:
        The calibration.

    Raises:
        CalibrationError: Fewer than :data:`MIN_VIEWS` usable views.
    """
    for attempt in range(2):
        used = [v for v in views if v.used]
        if len(used) < MIN_VIEWS:
            raise _too_few(views, what)
        obj, img = zip(*(_points(board, v) for v in used), strict=True)
        rms, K, dist, rvecs, tvecs, _, _, errors = cv2.calibrateCameraExtended(
            list(obj), list(img), image_size, None, None, criteria=_CRITERIA)
        errors = errors.reshape(-1)
        limit = max(3.0 * float(np.median(errors)), 1.0)
        if attempt == 1 or np.all(errors <= limit):
            break
        for v, e in zip(used, errors, strict=True):
            if e > limit:
                v.rejected = f"reprojection outlier ({e:.2f} px)"
    for v, e in zip(used, errors, strict=True):
        v.error_px = float(e)
    poses = []
    for rvec, tvec in zip(rvecs, tvecs, strict=True):
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec.reshape(3)
        poses.append(T)
    camera = PinholeCamera(K=K, width=image_size[0], height=image_size[1], dist=dist.reshape(-1))
    return MonoCalibration(camera, float(rms), views, poses)


def calibrate_stereo(board: CalibrationBoard, left_views: list[ScreenedView],
                     right_views: list[ScreenedView], image_size: tuple[int, int]
                     ) -> StereoCalibration:
    """Calibrate a stereo pair from views taken together (``left_views[i]``, ``right_views[i]``).

    Args:
        board: The board (a chessboard must not look the same turned over:
            :attr:`~radioguide.calibration.board.CalibrationBoard.rotation_ambiguous`).
        left_views: The left camera's views; changed in place as by :func:`calibrate_mono`.
        right_views: The right camera's views, as many.
        image_size: ``(width, height)`` of both cameras.

    Returns:
        The calibration.

    Raises:
        CalibrationError: An ambiguous board, or too few usable views or pairs.
    """
    if board.rotation_ambiguous:
        raise CalibrationError(f"a {board.inner[0]}x{board.inner[1]} chessboard looks the same "
                               "turned over, so the two cameras may number its corners "
                               "differently: use one with an even and an odd count (e.g. 9x6) "
                               "or a ChArUco board")
    left = calibrate_mono(board, left_views, image_size, "left camera")
    right = calibrate_mono(board, right_views, image_size, "right camera")
    obj, img_l, img_r, names = [], [], [], []
    for vl, vr in zip(left_views, right_views, strict=True):
        if not (vl.used and vr.used):
            continue
        assert vl.detection is not None and vr.detection is not None
        shared, il, ir = np.intersect1d(vl.detection.ids, vr.detection.ids, return_indices=True)
        if shared.size < _MIN_PAIR_CORNERS:
            continue
        obj.append(board.object_points(shared).astype(np.float32).reshape(-1, 1, 3))
        img_l.append(vl.detection.corners_px[il].astype(np.float32).reshape(-1, 1, 2))
        img_r.append(vr.detection.corners_px[ir].astype(np.float32).reshape(-1, 1, 2))
        names.append(vl.name)
    if len(obj) < MIN_VIEWS:
        raise CalibrationError(f"{len(obj)} pairs with the board usable in both cameras, at least "
                               f"{MIN_VIEWS} needed")
    kl, kr = left.camera, right.camera
    rms, _, _, _, _, R, T, _, _, _, _, errors = cv2.stereoCalibrateExtended(
        obj, img_l, img_r, kl.K, kl.dist, kr.K, kr.dist, image_size, None, None,
        flags=cv2.CALIB_FIX_INTRINSIC, criteria=_CRITERIA)
    rig = StereoRig(left=kl, right=kr, R=R, T=T.reshape(3))
    return StereoCalibration(rig, float(rms), left, right, names,
                             np.asarray(errors, dtype=np.float64).reshape(-1, 2))


def corner_coverage(views: list[ScreenedView], image_size: tuple[int, int],
                    cells: tuple[int, int] = (8, 6)) -> NDArray[np.int64]:
    """How many used corners fall in each cell of a grid over the image.

    Args:
        views: Screened views (only used ones count).
        image_size: ``(width, height)``.
        cells: ``(columns, rows)`` of the grid.

    Returns:
        (rows, columns) counts.
    """
    w, h = image_size
    grid = np.zeros((cells[1], cells[0]), dtype=np.int64)
    for v in views:
        if v.used and v.detection is not None:
            c = v.detection.corners_px
            cx = np.clip(((c[:, 0] + 0.5) / w * cells[0]).astype(int), 0, cells[0] - 1)
            cy = np.clip(((c[:, 1] + 0.5) / h * cells[1]).astype(int), 0, cells[1] - 1)
            np.add.at(grid, (cy, cx), 1)
    return grid
