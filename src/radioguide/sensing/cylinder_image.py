"""Where a cylinder of known radius lies in an image, from its two straight silhouette edges.

Helpers of :mod:`radioguide.sensing.silhouette`: each image edge back-projects to a plane
through the camera centre tangent to the cylinder (:func:`edge_plane`); a pixel's ray passes
the 3D axis at some distance and place along it (:func:`along_axis`); the cylinder's rims and
the band between two edges are sampled against a mask (:func:`rim_shares`, :func:`band_fill`).
Pixels are distorted image pixels, undistorted with the calibration where rays are needed.

Reference: R. Hartley, A. Zisserman, *Multiple View Geometry*, 2nd ed., ch. 8 (the contour
generator and back-projected planes).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera

__all__ = ["along_axis", "band_fill", "edge_plane", "least_edge_extent", "rim_shares",
           "tangent_axis", "undistort_px"]


def undistort_px(points_px: NDArray[np.float64], camera: PinholeCamera) -> NDArray[np.float64]:
    """(k, 2) pixels to (k, 2) normalised image coordinates (x / z, y / z), undistorted."""
    return cv2.undistortPoints(points_px.reshape(-1, 1, 2).astype(np.float64), camera.K,
                               camera.dist).reshape(-1, 2)


def edge_plane(edge_px: NDArray[np.float64], camera: PinholeCamera, inside: NDArray[np.float64]
               ) -> NDArray[np.float64]:
    """The back-projected plane of an edge line, through the camera centre.

    Args:
        edge_px: (k, 2) the edge's points, pixels.
        camera: The calibration.
        inside: (3,) a direction on the cylinder's side of the plane.

    Returns:
        (3,) unit normal, pointing towards ``inside``.
    """
    u = undistort_px(edge_px, camera)
    vx, vy, x0, y0 = cv2.fitLine(u.astype(np.float32), cv2.DIST_L2, 0, 1e-7, 1e-7).ravel()
    normal = np.array([-vy, vx, vy * x0 - vx * y0], np.float64)
    normal /= np.linalg.norm(normal)
    return normal if normal @ inside > 0 else -normal


def tangent_axis(n1: NDArray[np.float64], n2: NDArray[np.float64], radius_mm: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """The axis of the cylinder of ``radius_mm`` tangent to two planes through the camera.

    Args:
        n1: (3,) unit normal of one plane, pointing towards the cylinder.
        n2: (3,) the other's.
        radius_mm: The cylinder's radius.

    Returns:
        ``(q, u, distance)``: (3,) the axis's point nearest the camera centre, (3,) its unit
        direction, and that point's distance, mm (``radius / sin(alpha)``, ``2 alpha`` the
        angle between the planes). The axis lies in the plane that bisects them.
    """
    two_alpha = math.acos(float(np.clip(-n1 @ n2, -1.0, 1.0)))
    distance = radius_mm / max(math.sin(two_alpha / 2.0), 1e-12)
    u = np.cross(n1, n2)
    u /= max(float(np.linalg.norm(u)), 1e-300)
    bisector = (n1 + n2) / max(float(np.linalg.norm(n1 + n2)), 1e-300)
    return distance * bisector, u, distance


def least_edge_extent(a: NDArray[np.float64], b: NDArray[np.float64], n1: NDArray[np.float64],
                      n2: NDArray[np.float64], camera: PinholeCamera, radius_mm: float,
                      slack_px: float) -> float:
    """The shortest extent along the 3D axis (mm) that two edges allow within ``slack_px``.

    Far off, the two planes are nearly parallel: the angle between them, and so the distance
    and the axis's tilt along the line of sight, rest on a fraction of a pixel of each edge's
    direction, and the edges' extent along the axis with them. Each edge line is also turned
    about its middle so that its ends move ``slack_px`` across it, both ways; the extent (3rd
    to 97th percentile of the edge points along the axis) is the least over these.

    Args:
        a: (k, 2) one edge's points, pixels.
        b: (m, 2) the other's.
        n1: (3,) ``a``'s plane normal towards the cylinder (:func:`edge_plane`).
        n2: (3,) ``b``'s.
        camera: The calibration.
        radius_mm: The cylinder's radius.
        slack_px: How far each edge's ends may move, pixels.
    """
    points = np.concatenate([a, b])
    turned = [[n1], [n2]]
    for k, (edge, normal) in enumerate(((a, n1), (b, n2))):
        centre, direction = _fit(edge)
        t = (edge - centre) @ direction
        across = np.array([-direction[1], direction[0]])
        for sign in (-1.0, 1.0):
            ends = np.array([centre + t.min() * direction + sign * slack_px * across,
                             centre + t.max() * direction - sign * slack_px * across])
            rays = np.column_stack([undistort_px(ends, camera), np.ones(2)])
            plane = np.cross(rays[0], rays[1])
            plane /= max(float(np.linalg.norm(plane)), 1e-300)
            turned[k].append(plane if plane @ normal > 0 else -plane)
    extents = []
    for m1 in turned[0]:
        for m2 in turned[1]:
            q, u, _ = tangent_axis(m1, m2, radius_mm)
            lo, hi = np.percentile(along_axis(points, camera, q, u)[0], [3, 97])
            extents.append(float(hi - lo))
    return min(extents)


def along_axis(points_px: NDArray[np.float64], camera: PinholeCamera,
               q: NDArray[np.float64], u: NDArray[np.float64], sort: bool = True
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where each pixel's ray passes nearest the 3D axis ``q + s u``: ``s`` (mm) and how far.

    Args:
        points_px: (k, 2) pixels.
        camera: The calibration.
        q: (3,) a point of the axis, camera frame, mm.
        u: (3,) its unit direction.
        sort: Sort by ``s``.

    Returns:
        (k,) ``s`` (sorted if ``sort``) and (k,) the ray's distance from the axis there, mm.
    """
    if len(points_px) == 0:
        return np.zeros(0), np.zeros(0)
    rays = np.column_stack([undistort_px(points_px, camera), np.ones(len(points_px))])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    uv = rays @ u
    parallel = np.abs(1.0 - uv ** 2) < 1e-12
    s = np.where(parallel, 0.0, (uv * (rays @ q) - q @ u) / np.where(parallel, 1.0, 1.0 - uv ** 2))
    nearest = q[None] + s[:, None] * u[None]
    off = np.linalg.norm(nearest - (rays @ q + s * uv)[:, None] * rays, axis=1)
    off[parallel] = np.inf
    if sort:
        order = np.argsort(s)
        return s[order], off[order]
    return s, off


def rim_shares(mask: NDArray[np.bool_], camera: PinholeCamera, q: NDArray[np.float64],
               u: NDArray[np.float64], lo: float, hi: float, radius_mm: float,
               margin_mm: float, fraction: float = 0.9, inset_px: float = 4.0) -> list[float]:
    """Per side of the axis, the share of the cylinder's rim that lies in ``mask``.

    The rim runs ``fraction`` of the radius off the axis, across the viewing ray (nearer the
    axis where that would put it within ``inset_px`` of the silhouette: a far probe's radius
    is a few pixels), all along ``lo``-``hi`` less ``margin_mm`` at each end (where an end
    face, seen obliquely, cuts one side short).

    Args:
        mask: (H, W) the pixels the rim should lie on.
        camera: The calibration.
        q: (3,) a point of the axis, camera frame, mm.
        u: (3,) its unit direction.
        lo: The cylinder's extent along ``u`` from ``q``, mm: from...
        hi: ...to.
        radius_mm: The cylinder's radius.
        margin_mm: Left out at each end.
        fraction: The rim's offset from the axis, a share of the radius.
        inset_px: Least distance of the rim from the silhouette, pixels.

    Returns:
        One share per side with at least three rim points in the image (0, 1 or 2 of them).
    """
    h, w = mask.shape
    if hi - lo <= 2.0 * margin_mm:
        return []
    s = np.linspace(lo + margin_mm, hi - margin_mm, 40)
    on_axis = q[None] + s[:, None] * u[None]
    across = np.cross(u[None], on_axis)
    across /= np.maximum(np.linalg.norm(across, axis=1, keepdims=True), 1e-12)
    offset = np.clip(radius_mm - inset_px * np.abs(on_axis[:, 2]) / camera.K[0, 0], 0.0,
                     fraction * radius_mm)[:, None]
    shares = []
    for side in (-1.0, 1.0):
        rim = on_axis + side * offset * across
        px = cv2.projectPoints(rim, np.zeros(3), np.zeros(3), camera.K,
                               camera.dist)[0].reshape(-1, 2)
        x, y = np.round(px[:, 0]).astype(int), np.round(px[:, 1]).astype(int)
        inside = (x >= 0) & (x < w) & (y >= 0) & (y < h) & (rim[:, 2] > 0)
        if inside.sum() >= 3:
            shares.append(float(mask[y[inside], x[inside]].mean()))
    return shares


def band_fill(a: NDArray[np.float64], b: NDArray[np.float64], region: NDArray[np.bool_]
              ) -> float:
    """Share of samples between two edges' points (20-80 % across, where both run) in region.

    Args:
        a: (k, 2) one edge's points, pixels.
        b: (m, 2) the other's.
        region: (H, W) the probe's region.
    """
    direction = _image_direction(a, b)
    (pa, va), (pb, vb) = (_fit(a), _fit(b))
    ta, tb = (a - pa) @ direction, (b - pa) @ direction
    lo, hi = max(ta.min(), tb.min()), min(ta.max(), tb.max())
    if hi - lo < 2.0:
        lo, hi = min(ta.min(), tb.min()), max(ta.max(), tb.max())
    h, w = region.shape
    samples = []
    for t in np.linspace(lo, hi, 25):  # the points of each line at this coordinate along
        on_a = pa + t / (va @ direction) * va
        on_b = pb + (t - (pb - pa) @ direction) / (vb @ direction) * vb
        samples.append(on_a[None] + np.linspace(0.2, 0.8, 7)[:, None] * (on_b - on_a)[None])
    q = np.round(np.concatenate(samples)).astype(int)
    inside = (q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)
    if not inside.any():
        return 0.0
    return float(region[q[inside, 1], q[inside, 0]].mean())


def _image_direction(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The mean direction of the two edge lines, unit.

    (A wide, short silhouette's points spread more across than along, so their principal
    direction would not do.)
    """
    va, vb = _fit(a)[1], _fit(b)[1]
    mean = va + (vb if va @ vb >= 0 else -vb)
    return mean / np.linalg.norm(mean)


def _fit(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    vx, vy, x0, y0 = cv2.fitLine(points.astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01).ravel()
    return np.array([x0, y0], np.float64), np.array([vx, vy], np.float64)
