"""Stereo rig: two pinhole cameras and the left-to-right transform, with rectification.

Calibration files are OpenCV FileStorage YAML with the SCARED keys ``M1 D1 M2 D2 R T``
(``X_right = R @ X_left + T``, T in mm), as written by ``cv2.stereoCalibrate``; a one-camera
file has ``M1 D1`` only. radioguide also writes ``image_width`` and ``image_height``; files
without them (such as SCARED's ``endoscope_calibration.yaml``) need the image size from the
caller.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import CalibrationError
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import invert_transform, make_transform
from radioguide.utils.atomic import atomic_path

__all__ = ["Rectification", "StereoRig", "is_stereo_calibration", "load_camera_calibration",
           "load_stereo_calibration", "rectified_view", "save_camera_calibration",
           "save_stereo_calibration", "write_file_storage"]

REQUIRED_KEYS = ("M1", "D1", "M2", "D2", "R", "T")


@dataclass(frozen=True)
class Rectification:
    """Output of :meth:`StereoRig.rectify` (``cv2.stereoRectify``), plus remap tables.

    Attributes:
        R1: (3, 3) rotation from the left camera frame to the rectified left frame.
        R2: (3, 3) rotation from the right camera frame to the rectified right frame.
        P1: (3, 4) projection matrix of the rectified left camera.
        P2: (3, 4) projection matrix of the rectified right camera (``P2[0, 3] = -f * b``).
        Q: (4, 4) disparity-to-depth matrix.
        map_left: Pair of float32 remap tables for the left image.
        map_right: Pair of float32 remap tables for the right image.
    """

    R1: NDArray[np.float64]
    R2: NDArray[np.float64]
    P1: NDArray[np.float64]
    P2: NDArray[np.float64]
    Q: NDArray[np.float64]
    map_left: tuple[NDArray[np.float32], NDArray[np.float32]]
    map_right: tuple[NDArray[np.float32], NDArray[np.float32]]

    @property
    def focal_px(self) -> float:
        """Focal length of the rectified pair in pixels."""
        return float(self.P1[0, 0])

    @property
    def baseline_mm(self) -> float:
        """Baseline of the rectified pair in mm."""
        return float(-self.P2[0, 3] / self.P2[0, 0])

    def remap(self, left: NDArray, right: NDArray) -> tuple[NDArray, NDArray]:
        """Rectify an image pair (bilinear).

        Args:
            left: Left image, (H, W) or (H, W, C).
            right: Right image of the same size.

        Returns:
            The rectified left and right images.
        """
        lr = cv2.remap(left, *self.map_left, cv2.INTER_LINEAR)
        rr = cv2.remap(right, *self.map_right, cv2.INTER_LINEAR)
        return lr, rr


@dataclass(frozen=True, eq=False)
class StereoRig:
    """A calibrated stereo pair.

    Attributes:
        left: Left camera intrinsics (the reference frame of the rig).
        right: Right camera intrinsics.
        R: (3, 3) rotation, left camera frame to right camera frame.
        T: (3,) translation in mm, so that ``X_right = R @ X_left + T``.
    """

    left: PinholeCamera
    right: PinholeCamera
    R: NDArray[np.float64]
    T: NDArray[np.float64]

    def __post_init__(self) -> None:
        R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        T = np.asarray(self.T, dtype=np.float64).reshape(3)
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise CalibrationError("R must be a rotation matrix")
        if not np.all(np.isfinite(T)) or np.linalg.norm(T) <= 0:
            raise CalibrationError("the stereo baseline must be a finite, non-zero translation")
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "T", T)

    @property
    def T_right_left(self) -> NDArray[np.float64]:
        """(4, 4) transform from the left camera frame to the right camera frame."""
        return make_transform(self.R, self.T)

    @property
    def T_left_right(self) -> NDArray[np.float64]:
        """(4, 4) transform from the right camera frame to the left camera frame."""
        return invert_transform(self.T_right_left)

    @property
    def baseline_mm(self) -> float:
        """Distance between the two camera centres in mm."""
        return float(np.linalg.norm(self.T))

    def rectify(self, alpha: float = 0.0) -> Rectification:
        """Compute the rectifying transforms and remap tables (``cv2.stereoRectify``).

        Args:
            alpha: OpenCV's free-scaling parameter: 0 keeps only valid pixels, 1 keeps all.

        Returns:
            The rectification.
        """
        if self.left.size != self.right.size:
            raise CalibrationError("rectification needs both cameras at the same image size")
        R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
            self.left.K, self.left.dist, self.right.K, self.right.dist, self.left.size,
            self.R, self.T, flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)
        map_l = cv2.initUndistortRectifyMap(self.left.K, self.left.dist, R1, P1, self.left.size,
                                            cv2.CV_32FC1)
        map_r = cv2.initUndistortRectifyMap(self.right.K, self.right.dist, R2, P2,
                                            self.right.size, cv2.CV_32FC1)
        return Rectification(R1=R1, R2=R2, P1=P1, P2=P2, Q=Q, map_left=map_l, map_right=map_r)


def _read_matrix(fs: cv2.FileStorage, key: str, path: Path) -> NDArray[np.float64]:
    node = fs.getNode(key)
    if node.empty():
        raise CalibrationError(f"{path}: calibration key '{key}' is missing")
    mat = node.mat()
    if mat is None:
        raise CalibrationError(f"{path}: calibration key '{key}' is not a matrix")
    mat = np.asarray(mat, dtype=np.float64)
    if not np.all(np.isfinite(mat)):
        raise CalibrationError(f"{path}: calibration key '{key}' has non-finite values")
    return mat


def _open(p: Path) -> cv2.FileStorage:
    if not p.is_file():
        raise CalibrationError(f"{p}: calibration file not found")
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # OpenCV's parser raises either on junk
        raise CalibrationError(f"{p}: not an OpenCV FileStorage YAML/XML file") from exc
    if not fs.isOpened():
        raise CalibrationError(f"{p}: cannot open as OpenCV FileStorage")
    return fs


def _read(p: Path, keys: tuple[str, ...], image_size: tuple[int, int] | None
          ) -> tuple[dict[str, NDArray[np.float64]], tuple[int, int]]:
    """The matrices of ``keys`` and the image size of a calibration file."""
    fs = _open(p)
    try:
        if "M2" in keys and fs.getNode("M2").empty() and not (
                fs.getNode("M1").empty() or fs.getNode("D1").empty()):
            raise CalibrationError(f"{p}: a one-camera calibration (M1 D1); this needs a stereo "
                                   "one (M1 D1 M2 D2 R T): calibrate both cameras with "
                                   "`radioguide calibrate camera --left L --right R`")
        mats = {k: _read_matrix(fs, k, p) for k in keys}
        w_node, h_node = fs.getNode("image_width"), fs.getNode("image_height")
        if not w_node.empty() and not h_node.empty():
            size = (int(w_node.real()), int(h_node.real()))
        elif image_size is not None:
            size = (int(image_size[0]), int(image_size[1]))
        else:
            raise CalibrationError(f"{p}: no image_width/image_height; pass the image size")
    except cv2.error as exc:  # a node of the wrong type (a scalar where a map is expected)
        raise CalibrationError(f"{p}: malformed calibration (the SCARED keys "
                               f"{' '.join(keys)} must be matrices)") from exc
    finally:
        fs.release()
    for key in ("M1", "M2", "R"):
        if key in mats and mats[key].shape != (3, 3):
            raise CalibrationError(f"{p}: '{key}' must be 3x3, got {mats[key].shape}")
    return mats, size


def is_stereo_calibration(path: str | os.PathLike[str]) -> bool:
    """Whether a calibration file holds a second camera (``M2``).

    Raises:
        CalibrationError: The file is missing or not OpenCV FileStorage.
    """
    fs = _open(Path(path))
    try:
        return not fs.getNode("M2").empty()
    finally:
        fs.release()


def load_camera_calibration(path: str | os.PathLike[str],
                            image_size: tuple[int, int] | None = None) -> PinholeCamera:
    """Read the left (or only) camera of a calibration file (``M1 D1``; a stereo file too).

    Args:
        path: The YAML file.
        image_size: ``(width, height)``, used when the file does not store it.

    Returns:
        The camera.

    Raises:
        CalibrationError: As :func:`load_stereo_calibration`, for the keys ``M1 D1``; a stereo
            file is checked whole (a bad right camera is a bad file).
    """
    p = Path(path)
    if is_stereo_calibration(p):
        return load_stereo_calibration(p, image_size).left
    mats, size = _read(p, ("M1", "D1"), image_size)
    try:
        camera = PinholeCamera(K=mats["M1"], width=size[0], height=size[1], dist=mats["D1"])
    except CalibrationError as exc:
        raise CalibrationError(f"{p}: {exc}") from None
    _check_camera(camera, "M1", p)
    return camera


def load_stereo_calibration(path: str | os.PathLike[str],
                            image_size: tuple[int, int] | None = None) -> StereoRig:
    """Read a stereo calibration from OpenCV FileStorage YAML (SCARED keys).

    Args:
        path: The YAML file (e.g. SCARED's ``endoscope_calibration.yaml``).
        image_size: ``(width, height)``, used when the file does not store it.

    Returns:
        The rig.

    Raises:
        CalibrationError: If the file is missing or unreadable, a key is missing or malformed
            (a one-camera file says so), or the image size is known from neither the file nor
            the caller.
    """
    p = Path(path)
    mats, size = _read(p, REQUIRED_KEYS, image_size)
    if mats["T"].size != 3:
        raise CalibrationError(f"{p}: 'T' must have 3 elements, got {mats['T'].size}")
    try:
        left = PinholeCamera(K=mats["M1"], width=size[0], height=size[1], dist=mats["D1"])
        right = PinholeCamera(K=mats["M2"], width=size[0], height=size[1], dist=mats["D2"])
        rig = StereoRig(left=left, right=right, R=mats["R"], T=mats["T"].reshape(3))
    except CalibrationError as exc:
        raise CalibrationError(f"{p}: {exc}") from None
    _check_plausible(rig, p)
    return rig


def _check_camera(cam: PinholeCamera, name: str, path: Path) -> None:
    """Refuse intrinsics no real camera has (a typo, other units, a corrupt file).

    Focal lengths between 0.05 and 50 image widths (fields of view of about 170 to 1 degrees)
    with near-square pixels, the principal point inside the image, distortion coefficients
    below 1e4 and an image at most 100k px wide.
    """
    fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]
    if max(cam.width, cam.height) > 100_000:
        raise CalibrationError(f"{path}: image size {cam.width}x{cam.height} is implausible")
    if not 0.05 * cam.width <= fx <= 50 * cam.width or not 0.5 <= fy / fx <= 2.0:
        raise CalibrationError(f"{path}: '{name}' focal lengths {fx:.4g}, {fy:.4g} px are "
                               f"implausible for a {cam.width} px wide image")
    if not (0 <= cx <= cam.width and 0 <= cy <= cam.height):
        raise CalibrationError(f"{path}: '{name}' principal point ({cx:.4g}, {cy:.4g}) lies "
                               f"outside the {cam.width}x{cam.height} image")
    if np.max(np.abs(cam.dist)) >= 1e4:
        raise CalibrationError(f"{path}: distortion coefficients of '{name}' are implausible")


def _check_plausible(rig: StereoRig, path: Path) -> None:
    """Both cameras as :func:`_check_camera`, and a baseline of 0.1 mm to 2 m."""
    for name, cam in (("M1", rig.left), ("M2", rig.right)):
        _check_camera(cam, name, path)
    b = rig.baseline_mm
    if not 0.1 <= b <= 2000.0:
        hint = " (T is in mm; is it in metres?)" if b < 0.1 else ""
        raise CalibrationError(f"{path}: stereo baseline {b:.4g} mm is implausible{hint}")


def write_file_storage(path: str | os.PathLike[str], entries: Mapping[str, object]) -> None:
    """Write matrices and scalars as OpenCV FileStorage YAML, in order, atomically.

    Args:
        path: Destination ``.yaml`` file.
        entries: Key -> numpy array or scalar (``cv2.FileStorage.write`` values).
    """
    with atomic_path(path) as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        for key, value in entries.items():
            fs.write(key, value)
        fs.release()


def _camera_entries(camera: PinholeCamera, k: int) -> dict[str, object]:
    return {f"M{k}": camera.K, f"D{k}": camera.dist.reshape(1, -1)}


def save_camera_calibration(camera: PinholeCamera, path: str | os.PathLike[str],
                            extra: Mapping[str, float | int | str] | None = None) -> None:
    """Write one camera as OpenCV FileStorage YAML (``M1 D1`` and the image size), atomically.

    Args:
        camera: The camera.
        path: Destination ``.yaml`` file.
        extra: Further scalar entries (e.g. ``rms_px``).
    """
    write_file_storage(path, {**_camera_entries(camera, 1), "image_width": camera.width,
                              "image_height": camera.height, **(extra or {})})


def save_stereo_calibration(rig: StereoRig, path: str | os.PathLike[str],
                            extra: Mapping[str, float | int | str] | None = None) -> None:
    """Write a rig as OpenCV FileStorage YAML (SCARED keys plus the image size), atomically.

    Args:
        rig: The rig.
        path: Destination ``.yaml`` file.
        extra: Further scalar entries (e.g. ``rms_px``).
    """
    write_file_storage(path, {**_camera_entries(rig.left, 1), **_camera_entries(rig.right, 2),
                              "R": rig.R, "T": rig.T.reshape(3, 1),
                              "image_width": rig.left.width, "image_height": rig.left.height,
                              **(extra or {})})


def rectified_view(rig: StereoRig) -> tuple[NDArray[np.float64], float, bool]:
    """Rectified K, baseline, and whether the rig needs remapping first."""
    rectified = (np.allclose(rig.R, np.eye(3), atol=1e-9) and rig.T[0] < 0 and abs(rig.T[1]) < 1e-9
                 and abs(rig.T[2]) < 1e-9 and not rig.left.has_distortion
                 and not rig.right.has_distortion and np.allclose(rig.left.K, rig.right.K))
    if rectified:
        return rig.left.K, rig.baseline_mm, False
    rect = rig.rectify()
    return rect.P1[:, :3], rect.baseline_mm, True
