"""Pinhole camera with OpenCV lens distortion.

Pixel convention: x to the right, y down, integer coordinates at pixel centres, so pixel
``(u, v)`` covers ``[u - 0.5, u + 0.5) x [v - 0.5, v + 0.5)``. Camera frame: OpenCV axes
(+x right, +y down, +z forward along the optical axis), mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from radioguide.errors import CalibrationError

__all__ = ["PinholeCamera"]


def _as_distortion(dist: ArrayLike | None) -> NDArray[np.float64]:
    if dist is None:
        return np.zeros(5)
    d = np.asarray(dist, dtype=np.float64).reshape(-1)
    if d.size not in (4, 5, 8, 12, 14):
        raise CalibrationError(f"distortion must have 4, 5, 8, 12 or 14 coefficients, got {d.size}")
    return d


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """Intrinsics of one camera.

    Attributes:
        K: (3, 3) intrinsic matrix in pixels (``fx, fy, cx, cy``).
        dist: OpenCV distortion coefficients ``(k1, k2, p1, p2[, k3[, ...]])``.
        width: Image width in pixels.
        height: Image height in pixels.
    """

    K: NDArray[np.float64]
    width: int
    height: int
    dist: NDArray[np.float64] = field(default_factory=lambda: np.zeros(5))

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise CalibrationError("camera matrix must be a finite 3x3 matrix")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CalibrationError("focal lengths must be positive")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise CalibrationError(f"image size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", _as_distortion(self.dist))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @classmethod
    def from_fov(cls, width: int, height: int, fov_x_deg: float,
                 dist: ArrayLike | None = None) -> PinholeCamera:
        """Camera with square pixels, principal point at the image centre and a horizontal FOV.

        Args:
            width: Image width in pixels.
            height: Image height in pixels.
            fov_x_deg: Horizontal field of view in degrees, in (0, 180).
            dist: Optional OpenCV distortion coefficients.

        Returns:
            The camera.
        """
        if not 0.0 < fov_x_deg < 180.0:
            raise CalibrationError(f"field of view must be in (0, 180) degrees, got {fov_x_deg}")
        f = (width / 2.0) / np.tan(np.deg2rad(fov_x_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
        return cls(K=K, width=width, height=height, dist=_as_distortion(dist))

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return bool(np.any(self.dist != 0.0))

    @property
    def size(self) -> tuple[int, int]:
        """Image size as ``(width, height)``, as OpenCV takes it."""
        return (self.width, self.height)

    def scaled(self, factor: float) -> PinholeCamera:
        """The same camera at a different resolution (pixel centres stay consistent).

        Args:
            factor: Resolution scale, e.g. 0.5 for half size.

        Returns:
            A new camera of size ``round(width * factor) x round(height * factor)``.
        """
        w, h = round(self.width * factor), round(self.height * factor)
        sx, sy = w / self.width, h / self.height
        K = self.K.copy()
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return PinholeCamera(K=K, width=w, height=h, dist=self.dist.copy())

    def project(self, points_cam: ArrayLike) -> NDArray[np.float64]:
        """Project camera-frame points to pixels, with distortion.

        Args:
            points_cam: (..., 3) points in the camera frame, mm.

        Returns:
            (..., 2) pixel coordinates; NaN for points with ``z <= 0``.
        """
        p = np.asarray(points_cam, dtype=np.float64)
        shape = p.shape[:-1]
        flat = p.reshape(-1, 3)
        out = np.full((flat.shape[0], 2), np.nan)
        front = flat[:, 2] > 0
        if np.any(front):
            xn = flat[front, :2] / flat[front, 2:3]
            out[front] = self.distort_normalized(xn) @ self.K[:2, :2].T + self.K[:2, 2]
        return out.reshape(*shape, 2)

    def distort_normalized(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Apply the distortion model to ideal normalised coordinates.

        Args:
            xy: (N, 2) ideal normalised image coordinates ``(X/Z, Y/Z)``.

        Returns:
            (N, 2) distorted normalised coordinates.
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if not self.has_distortion:
            return xy.copy()
        pts = np.column_stack([xy, np.ones(len(xy))])
        img, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), np.eye(3), self.dist)
        return img.reshape(-1, 2)

    def undistort_pixels(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Ideal normalised coordinates ``(X/Z, Y/Z)`` of distorted pixels.

        Args:
            pixels: (N, 2) pixel coordinates.

        Returns:
            (N, 2) normalised coordinates, iterated to 1e-12 so that re-distorting them lands on
            the input to well under 1e-6 px for realistic lenses.
        """
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        xn = (px - self.K[:2, 2]) @ np.linalg.inv(self.K[:2, :2]).T
        if not self.has_distortion:
            return xn
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        und = cv2.undistortPointsIter(px.reshape(-1, 1, 2), self.K, self.dist, None, None, crit)
        return und.reshape(-1, 2)

    def pixel_rays(self) -> NDArray[np.float64]:
        """Viewing rays through every pixel centre.

        Returns:
            (height, width, 3) directions ``(X/Z, Y/Z, 1)`` in the camera frame (not unit).
        """
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64),
                           np.arange(self.height, dtype=np.float64))
        xn = self.undistort_pixels(np.column_stack([u.ravel(), v.ravel()]))
        rays = np.empty((self.height * self.width, 3))
        rays[:, :2] = xn
        rays[:, 2] = 1.0
        return rays.reshape(self.height, self.width, 3)

    def backproject(self, pixels: ArrayLike, depth: ArrayLike) -> NDArray[np.float64]:
        """Lift pixels with known depth (z, mm) to camera-frame points.

        Args:
            pixels: (N, 2) pixel coordinates.
            depth: (N,) depth z in mm.

        Returns:
            (N, 3) points in the camera frame.
        """
        xn = self.undistort_pixels(pixels)
        z = np.asarray(depth, dtype=np.float64).reshape(-1, 1)
        return np.column_stack([xn, np.ones(len(xn))]) * z

    def in_image(self, pixels: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether pixels fall inside the image, at least ``margin`` px from the border.

        Args:
            pixels: (..., 2) pixel coordinates.
            margin: Border in pixels.

        Returns:
            (...,) boolean mask (False for NaN).
        """
        p = np.asarray(pixels, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return ((p[..., 0] >= -0.5 + margin) & (p[..., 0] < self.width - 0.5 - margin)
                    & (p[..., 1] >= -0.5 + margin) & (p[..., 1] < self.height - 0.5 - margin))
