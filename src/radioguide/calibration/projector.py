"""Projector calibration from Gray-code captures of a board, and its file.

The standard camera-projector method (D. Moreno and G. Taubin, "Simple, accurate, and robust
projector-camera calibration", 3DIMPVT 2012): at every board pose the board's corners are found
in the camera (the ``white`` capture) and the structured-light stack is decoded, giving for each
camera pixel the projector pixel that lights it. Around each corner a *local homography* from
camera to projector pixels, fitted to the decoded pixels there, carries the corner into the
projector's image. The projector is then calibrated like a camera that sees the board at those
points, and camera and projector together as a stereo pair with the camera's intrinsics held.

The projector is a pinhole without distortion here (what
:func:`radioguide.surface.structured_light.depth_from_projector` triangulates with).

Projector file (OpenCV FileStorage YAML): ``MP`` (3x3 intrinsics), ``R`` and ``T`` (camera to
projector, ``X_projector = R X_camera + T``, mm), ``projector_width``, ``projector_height``,
``rms_px``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.calibration.board import CalibrationBoard, Detection
from radioguide.errors import CalibrationError
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import invert_transform, make_transform
from radioguide.geometry.stereo import write_file_storage
from radioguide.surface.structured_light import ProjectorCodes

__all__ = ["ProjectorCalibration", "calibrate_projector", "load_projector_calibration",
           "projector_corners", "save_projector_calibration"]

_MIN_VIEWS = 4
_MIN_PIXELS = 30
_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
_NO_DISTORTION = (cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2
                  | cv2.CALIB_FIX_K3)


@dataclass(frozen=True)
class ProjectorCalibration:
    """A projector's intrinsics and its pose beside the camera.

    Attributes:
        projector: The projector as a pinhole.
        T_cam_projector: (4, 4) its pose in the camera frame.
        rms_px: RMS reprojection error of the camera-projector fit, px.
        views: Board poses used.
    """

    projector: PinholeCamera
    T_cam_projector: NDArray[np.float64]
    rms_px: float
    views: int


def projector_corners(detection: Detection, codes: ProjectorCodes, radius_px: float
                      ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The board's corners in the projector's image, by local homographies.

    Args:
        detection: The corners in the camera image.
        codes: The decoded projector pixel of each camera pixel.
        radius_px: Camera pixels within this distance of a corner are used.

    Returns:
        (N, 2) projector pixels (NaN where fewer than 30 decoded pixels surround the corner or
        the fit fails) and the (N,) mask of those found.
    """
    h, w = codes.column.shape
    out = np.full((len(detection.ids), 2), np.nan)
    r = int(np.ceil(radius_px))
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    disc = dx * dx + dy * dy <= radius_px * radius_px
    for k, (x, y) in enumerate(detection.corners_px):
        cx, cy = int(round(x)), int(round(y))
        xs, ys = cx + dx[disc], cy + dy[disc]
        inside = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
        xs, ys = xs[inside], ys[inside]
        col, row = codes.column[ys, xs], codes.row[ys, xs]
        ok = np.isfinite(col) & np.isfinite(row)
        if ok.sum() < _MIN_PIXELS:
            continue
        src = np.column_stack([xs[ok], ys[ok]]).astype(np.float64)
        dst = np.column_stack([col[ok], row[ok]]).astype(np.float64)
        H, _ = cv2.findHomography(src, dst, cv2.LMEDS)
        if H is None:
            continue
        p = H @ np.array([x, y, 1.0])
        out[k] = p[:2] / p[2]
    return out, np.all(np.isfinite(out), axis=1)


def calibrate_projector(board: CalibrationBoard, views: list[tuple[Detection, ProjectorCodes]],
                        camera: PinholeCamera, projector_size: tuple[int, int]
                        ) -> ProjectorCalibration:
    """Calibrate a projector from board poses seen by a calibrated camera.

    Args:
        board: The board.
        views: Per board pose, the corners in the camera and the decoded stack.
        camera: The calibrated camera.
        projector_size: ``(width, height)`` of the projector, px.

    Returns:
        The calibration.

    Raises:
        CalibrationError: Fewer than 4 usable board poses.
    """
    obj, cam_pts, proj_pts = [], [], []
    for det, codes in views:
        spacing = np.median(np.linalg.norm(np.diff(det.corners_px, axis=0), axis=1))
        pts, found = projector_corners(det, codes, max(5.0, 0.45 * float(spacing)))
        if found.sum() < max(6, board.n_corners // 2):
            continue
        obj.append(board.object_points(det.ids[found]).astype(np.float32).reshape(-1, 1, 3))
        cam_pts.append(det.corners_px[found].astype(np.float32).reshape(-1, 1, 2))
        proj_pts.append(pts[found].astype(np.float32).reshape(-1, 1, 2))
    if len(obj) < _MIN_VIEWS:
        raise CalibrationError(f"{len(obj)} board poses with the corners decoded in the "
                               f"projector, at least {_MIN_VIEWS} needed: is the board lit by "
                               "the whole stack, and in focus?")
    _, K_p, _, _, _ = cv2.calibrateCamera(obj, proj_pts, projector_size, None, None,
                                          flags=_NO_DISTORTION, criteria=_CRITERIA)
    rms, _, _, _, _, R, T, _, _ = cv2.stereoCalibrate(
        obj, cam_pts, proj_pts, camera.K, camera.dist, K_p, np.zeros(5), camera.size,
        flags=cv2.CALIB_FIX_INTRINSIC, criteria=_CRITERIA)
    projector = PinholeCamera(K=K_p, width=projector_size[0], height=projector_size[1])
    T_cam_projector = invert_transform(make_transform(R, T.reshape(3)))
    return ProjectorCalibration(projector, T_cam_projector, float(rms), len(obj))


def save_projector_calibration(cal: ProjectorCalibration, path: str | os.PathLike[str]) -> None:
    """Write the projector file (module docstring), atomically."""
    T = invert_transform(cal.T_cam_projector)
    write_file_storage(path, {"MP": cal.projector.K, "R": T[:3, :3], "T": T[:3, 3].reshape(3, 1),
                              "projector_width": cal.projector.width,
                              "projector_height": cal.projector.height, "rms_px": cal.rms_px,
                              "views": cal.views})


def load_projector_calibration(path: str | os.PathLike[str]
                               ) -> tuple[PinholeCamera, NDArray[np.float64]]:
    """Read a projector file: the projector and ``T_cam_projector``.

    Raises:
        CalibrationError: A missing or malformed file.
    """
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(f"{p}: projector calibration not found")
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        raise CalibrationError(f"{p}: not an OpenCV FileStorage file") from exc
    try:
        nodes = {k: fs.getNode(k) for k in ("MP", "R", "T", "projector_width",
                                             "projector_height")}
        missing = [k for k, n in nodes.items() if n.empty()]
        if missing:
            raise CalibrationError(f"{p}: not a projector calibration (no {', '.join(missing)}: "
                                   "write one with `radioguide calibrate projector`)")
        K, R, T = (np.asarray(nodes[k].mat(), dtype=np.float64) for k in ("MP", "R", "T"))
        size = int(nodes["projector_width"].real()), int(nodes["projector_height"].real())
    except (cv2.error, TypeError, ValueError) as exc:
        raise CalibrationError(f"{p}: malformed projector calibration") from exc
    finally:
        fs.release()
    if K.shape != (3, 3) or R.shape != (3, 3) or T.size != 3 or not np.all(
            np.isfinite(np.concatenate([K.ravel(), R.ravel(), T.ravel()]))):
        raise CalibrationError(f"{p}: MP and R must be 3x3 and T 3 numbers")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
        raise CalibrationError(f"{p}: R is not a rotation")
    projector = PinholeCamera(K=K, width=size[0], height=size[1])
    return projector, invert_transform(make_transform(R, T.reshape(3)))
