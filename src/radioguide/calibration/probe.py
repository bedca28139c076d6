"""The marker on the real probe: where the tip and the axis are in the marker's frame.

A hand-wrapped strip sits a little off: the tracker measures the marker's frame M (the printed
design), and the probe's frame P (tip at the origin, +z along the axis) differs from it by
``T_marker_probe``. Two standard procedures find it:

- **Pivot calibration**: the tip held in a divot while the probe is rocked. Every pose
  ``T_cam_marker = [R_i | t_i]`` then maps the tip ``p_M`` to the same point ``p_cam``:
  ``R_i p_M + t_i = p_cam``, linear in ``(p_M, p_cam)`` and solved by least squares over all
  poses, dropping poses whose residual stands out (the algebraic pivot calibration of
  image-guided surgery toolkits, e.g. Yaniv, "Which pivot calibration?", SPIE Medical Imaging
  2015).
- **Axis calibration** from the probe's silhouette: each side of a cylinder's outline in the
  image back-projects to a plane through the lens that touches the cylinder, so contains a line
  parallel to the axis. The planes' normals, turned into the marker's frame, are therefore all
  perpendicular to the axis ``d_M``: ``d_M`` is the direction least along them (the smallest
  eigenvector of the sum of their outer products), from views in many orientations.

The tip is on the axis, so ``T_marker_probe`` has the tip as its translation and ``d_M`` as its
third column; its first column is the marker's +x made perpendicular to the axis (the turn
about a cylinder's axis does not change where it senses).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import CalibrationError
from radioguide.geometry.camera import PinholeCamera

__all__ = ["PivotResult", "ProbeCalibration", "axis_from_planes", "calibrate_probe",
           "pivot_calibration", "probe_frame", "silhouette_planes"]

_MIN_POSES = 6


@dataclass(frozen=True)
class PivotResult:
    """A pivot calibration.

    Attributes:
        tip_marker_mm: (3,) the tip in the marker's frame, mm.
        pivot_cam_mm: (3,) the divot in the camera frame, mm.
        rms_mm: RMS distance of the inlier poses' tips from the divot, mm.
        inliers: (N,) which poses were kept.
        spread_deg: Largest angle between two kept poses' axes, degrees (the rocking).
    """

    tip_marker_mm: NDArray[np.float64]
    pivot_cam_mm: NDArray[np.float64]
    rms_mm: float
    inliers: NDArray[np.bool_]
    spread_deg: float


def _solve_pivot(T: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    n = len(T)
    A = np.zeros((3 * n, 6))
    A[:, :3] = T[:, :3, :3].reshape(3 * n, 3)
    A[:, 3:] = -np.tile(np.eye(3), (n, 1))
    b = -T[:, :3, 3].reshape(3 * n)
    x = np.asarray(np.linalg.lstsq(A, b, rcond=None)[0], dtype=np.float64)
    return x[:3], x[3:]


def pivot_calibration(T_cam_marker: NDArray[np.float64], min_spread_deg: float = 10.0
                      ) -> PivotResult:
    """Where the tip is in the marker's frame, from poses pivoting about it.

    Args:
        T_cam_marker: (N, 4, 4) tracked marker poses (the camera still, the tip in a divot).
        min_spread_deg: The poses' axes must spread at least this much.

    Returns:
        The result. Outliers (a residual above 3 times the median and above 0.5 mm) are
        dropped and the fit repeated until none is left.

    Raises:
        CalibrationError: Fewer than 6 usable poses, or too little rocking to fix the tip.
    """
    T = np.asarray(T_cam_marker, dtype=np.float64).reshape(-1, 4, 4)
    keep = np.all(np.isfinite(T.reshape(len(T), -1)), axis=1)
    for _ in range(10):
        if keep.sum() < _MIN_POSES:
            raise CalibrationError(f"{int(keep.sum())} usable pivot poses, at least "
                                   f"{_MIN_POSES} needed: keep the probe's marker in view")
        tip, pivot = _solve_pivot(T[keep])
        residual = np.linalg.norm(T[:, :3, :3] @ tip + T[:, :3, 3] - pivot, axis=1)
        limit = max(3.0 * float(np.median(residual[keep])), 0.5)
        bad = keep & (residual > limit)
        if not bad.any():
            break
        keep &= ~bad
    axes = T[keep, :3, 2]
    cos = np.clip(axes @ axes.T, -1.0, 1.0)
    spread = float(np.rad2deg(np.arccos(cos.min())))
    if spread < min_spread_deg:
        raise CalibrationError(f"the probe was rocked only {spread:.1f} degrees: rock it at "
                               f"least {min_spread_deg:g} degrees (20-30 is better) about the "
                               "divot")
    rms = float(np.sqrt(np.mean(residual[keep] ** 2)))
    return PivotResult(tip, pivot, rms, keep, spread)


def silhouette_planes(gray: NDArray[np.uint8], camera: PinholeCamera,
                      T_cam_marker: NDArray[np.float64], tip_marker_mm: NDArray[np.float64],
                      axis_marker: NDArray[np.float64], radius_mm: float,
                      span_mm: tuple[float, float], band_px: float = 6.0
                      ) -> list[NDArray[np.float64]]:
    """The planes through the lens that touch the probe along its two outline edges.

    The outline predicted from the pose and the current axis is searched across, ``band_px``
    either side, for the strongest edge at each of 40 stations along the body; the edge points
    (undistorted to rays) are fitted by a plane through the lens, refitted without points off
    it by more than 3 times their median.

    Args:
        gray: (H, W) uint8 image.
        camera: The camera.
        T_cam_marker: (4, 4) the marker's pose.
        tip_marker_mm: (3,) the tip in the marker's frame.
        axis_marker: (3,) the axis direction in the marker's frame (a guess: the marker's +z).
        radius_mm: The probe's radius.
        span_mm: ``(near, far)`` distances behind the tip between which the body is searched
            (clear of the grasper's jaws).
        band_px: Search half-width across the outline, px.

    Returns:
        The unit normals (camera frame) of the planes found: 0, 1 or 2.
    """
    R, t = T_cam_marker[:3, :3], T_cam_marker[:3, 3]
    c0 = R @ tip_marker_mm + t
    a = R @ (axis_marker / np.linalg.norm(axis_marker))
    s = -np.linspace(span_mm[0], span_mm[1], 40)
    centres = c0 + s[:, None] * a
    w_perp = centres - (centres @ a)[:, None] * a  # from the lens to the axis, across it
    dist = np.linalg.norm(w_perp, axis=1, keepdims=True)
    if np.any(dist <= radius_mm * 1.05):
        return []
    u = w_perp / dist
    v = np.cross(a, u)
    k = radius_mm / dist
    planes = []
    gray_f = gray.astype(np.float32)
    for side in (-1.0, 1.0):
        contact = centres - radius_mm * k * u + side * radius_mm * np.sqrt(1 - k * k) * v
        px = camera.project(contact)
        if not np.all(np.isfinite(px)):
            continue
        direction = np.gradient(px, axis=0)
        normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
        axis_px = camera.project(centres)
        outward = np.sign(np.sum((px - axis_px) * normal, axis=1, keepdims=True))
        normal *= np.where(outward == 0, 1.0, outward)  # from the body out
        offsets = np.linspace(band_px, -band_px, int(8 * band_px) + 1)  # outside in
        pts = px[:, None, :] + offsets[None, :, None] * normal[:, None, :]
        inside = camera.in_image(pts, margin=2.0).all(axis=1)
        if inside.sum() < 10:
            continue
        prof = cv2.remap(gray_f, pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32),
                         cv2.INTER_LINEAR)
        grad = np.abs(np.gradient(cv2.GaussianBlur(prof, (1, 5), 0), axis=1))
        # the outline is the outermost strong edge: the strip's own edges lie inside it
        strong_at = grad[:, 2:-2] >= 0.5 * grad[:, 2:-2].max(axis=1, keepdims=True)
        first = np.argmax(strong_at, axis=1) + 2
        rows = np.arange(len(first))
        best = first.copy()
        for _ in range(4):  # climb to the local maximum of that edge
            up = np.minimum(best + 1, grad.shape[1] - 2)
            best = np.where(grad[rows, up] > grad[rows, best], up, best)
        g0, g1, g2 = grad[rows, best - 1], grad[rows, best], grad[rows, best + 1]
        denom = g0 - 2 * g1 + g2
        sub = np.where(np.abs(denom) > 1e-9, 0.5 * (g0 - g2) / denom, 0.0)
        step = offsets[1] - offsets[0]
        edge = px + ((offsets[best] + np.clip(sub, -0.5, 0.5) * step)[:, None]) * normal
        strong = inside & (g1 > 0.25 * np.median(g1[inside]) + 1e-6)
        plane = _plane_through_lens(camera, edge[strong])
        if plane is not None:
            planes.append(plane)
    return planes


def _plane_through_lens(camera: PinholeCamera, pixels: NDArray[np.float64]
                        ) -> NDArray[np.float64] | None:
    if len(pixels) < 10:
        return None
    rays = np.column_stack([camera.undistort_pixels(pixels), np.ones(len(pixels))])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    keep = np.ones(len(rays), bool)
    for _ in range(3):
        n = np.linalg.svd(rays[keep])[2][-1]
        off = np.abs(rays @ n)
        keep = off <= max(3.0 * float(np.median(off[keep])), 1e-5)
        if keep.sum() < 10:
            return None
    return np.linalg.svd(rays[keep])[2][-1]


def axis_from_planes(normals_marker: NDArray[np.float64], guess: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], float]:
    """The axis direction perpendicular to every tangent plane's normal (marker frame).

    Args:
        normals_marker: (M, 3) unit plane normals turned into the marker's frame.
        guess: (3,) the direction the axis should roughly have (its sign is taken from it).

    Returns:
        The unit axis and the RMS of ``n . d`` over the planes (the sine of their misfit).

    Raises:
        CalibrationError: Fewer than 6 planes, or planes that do not fix the axis (all from
            one orientation).
    """
    n = np.asarray(normals_marker, dtype=np.float64).reshape(-1, 3)
    if len(n) < _MIN_POSES:
        raise CalibrationError(f"the probe's outline was found in {len(n)} views' edges, at "
                               f"least {_MIN_POSES} needed")
    values, vectors = np.linalg.eigh(n.T @ n)
    if values[1] < 0.05 * values[2]:
        raise CalibrationError("the outline edges come from too few orientations to fix the "
                               "axis: rock and turn the probe")
    d = vectors[:, 0]
    d = d if d @ guess >= 0 else -d
    return d, float(np.sqrt(np.mean((n @ d) ** 2)))


def probe_frame(tip_marker_mm: NDArray[np.float64], axis_marker: NDArray[np.float64]
                ) -> NDArray[np.float64]:
    """``T_marker_probe``: the probe's frame (tip, axis) in the marker's frame.

    Args:
        tip_marker_mm: (3,) the tip.
        axis_marker: (3,) the axis (towards the tissue).

    Returns:
        (4, 4); its x axis is the marker's +x made perpendicular to the axis.
    """
    z = np.asarray(axis_marker, dtype=np.float64) / np.linalg.norm(axis_marker)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = tip_marker_mm
    return T


@dataclass(frozen=True)
class ProbeCalibration:
    """Where the probe is on its marker, from a pivot recording.

    Attributes:
        T_marker_probe: (4, 4) the probe's frame in the marker's.
        pivot: The pivot calibration (the tip).
        axis_planes: Outline planes the axis rests on.
        axis_misfit_deg: RMS angle between the axis and those planes, degrees.
        frames: Frames read; ``pivot.inliers`` covers those where the marker was tracked.
    """

    T_marker_probe: NDArray[np.float64]
    pivot: PivotResult
    axis_planes: int
    axis_misfit_deg: float
    frames: int

    def details(self) -> dict[str, object]:
        """The figures ``marker.json`` keeps under ``probe_calibration``."""
        tilt = float(np.rad2deg(np.arccos(np.clip(self.T_marker_probe[2, 2], -1.0, 1.0))))
        return {"method": "pivot (tip) + outline planes (axis)", "frames": self.frames,
                "pivot_poses": int(self.pivot.inliers.sum()),
                "pivot_rms_mm": self.pivot.rms_mm, "pivot_spread_deg": self.pivot.spread_deg,
                "tip_marker_mm": self.pivot.tip_marker_mm.tolist(),
                "axis_marker": self.T_marker_probe[:3, 2].tolist(), "axis_tilt_deg": tilt,
                "axis_planes": self.axis_planes, "axis_misfit_deg": self.axis_misfit_deg}


def calibrate_probe(poses: list[NDArray[np.float64]], images: list[NDArray[np.uint8]],
                    camera: PinholeCamera, radius_mm: float, body_length_mm: float
                    ) -> ProbeCalibration:
    """Tip by pivot calibration, then the axis from the outline, refined three times.

    Args:
        poses: (4, 4) tracked marker pose of each frame (NaN where not tracked).
        images: (H, W) uint8 grey frames, as many.
        camera: The camera.
        radius_mm: The probe's radius.
        body_length_mm: The probe body's length (the outline is searched over its front 55 %,
            clear of a grasper holding the back).

    Returns:
        The calibration.

    Raises:
        CalibrationError: Too few tracked poses, too little rocking, or too few outline edges.
    """
    T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    pivot = pivot_calibration(T)
    guess = np.array([0.0, 0.0, 1.0])
    axis, misfit, planes = guess, 0.0, 0
    for _ in range(3):  # the outline is searched where the current axis puts it
        normals = [T_i[:3, :3].T @ n
                   for T_i, img, ok in zip(T, images, pivot.inliers, strict=True) if ok
                   for n in silhouette_planes(img, camera, T_i, pivot.tip_marker_mm, axis,
                                              radius_mm, (1.0, 0.55 * body_length_mm))]
        axis, misfit = axis_from_planes(np.array(normals), guess)
        planes = len(normals)
    return ProbeCalibration(probe_frame(pivot.tip_marker_mm, axis), pivot, planes,
                            float(np.rad2deg(np.arcsin(min(misfit, 1.0)))), len(T))
