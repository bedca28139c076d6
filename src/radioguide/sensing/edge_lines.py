"""Straight edges about an image region: sub-pixel steps across its outline, RANSAC lines.

Used by :mod:`radioguide.sensing.silhouette` for a cylinder's two silhouette edges:

- :func:`outline` and :func:`outward_normals`: a mask's outer contour and its normals;
- :func:`edge_steps`: across each outline point (along its normal, a few pixels either way),
  where a channel rises most steeply outwards, to a quarter pixel (a parabola through the
  gradient's peak); optionally only sharp steps (an object's edge, not a shading ramp);
- :func:`straight_edges`: sequential RANSAC (M. A. Fischler, R. C. Bolles, CACM 24(6), 1981)
  over those points, each line one unbroken run whose points face the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["StraightEdge", "edge_steps", "outline", "outward_normals", "straight_edges"]


@dataclass(frozen=True)
class StraightEdge:
    """A straight edge: its sub-pixel points and the unit normal pointing out of the probe."""

    points: NDArray[np.float64]
    outward: NDArray[np.float64]


def outward_normals(contour: NDArray[np.float64], mask: NDArray[np.bool_], reach: int = 3
                    ) -> NDArray[np.float64]:
    """(k, 2) unit normals of a closed outline, pointing out of ``mask``."""
    tangent = np.roll(contour, -reach, axis=0) - np.roll(contour, reach, axis=0)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-9)
    h, w = mask.shape
    probe = np.round(contour + 2.0 * normal).astype(int)
    probe[:, 0] = np.clip(probe[:, 0], 0, w - 1)
    probe[:, 1] = np.clip(probe[:, 1], 0, h - 1)
    inward = mask[probe[:, 1], probe[:, 0]]
    normal[inward] *= -1.0
    return normal


def outline(region: NDArray[np.bool_]) -> NDArray[np.float64]:
    """(k, 2) pixels (x, y) of the largest outer contour of a mask, in order around it."""
    contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    return max(contours, key=len).reshape(-1, 2).astype(np.float64)


def edge_steps(channel: NDArray[np.float32], points: NDArray[np.float64],
               outward: NDArray[np.float64], min_step: float, min_sharpness: float = 0.0,
               half_px: float = 5.0, step_px: float = 0.25
               ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Where ``channel`` rises most steeply along each point's ``outward`` (k, 2) normal.

    ``min_sharpness``: the least share of the rise over 8 px that must happen within 3 px of
    the peak (an object's edge is a step; the shading across a lit cylinder is a ramp).

    Returns:
        (m, 2) sub-pixel edge points, within ``half_px`` of their outline points (those with no
        step of ``min_step`` per pixel dropped), and (k,) which outline points gave one.
    """
    if len(points) == 0:
        return np.zeros((0, 2)), np.zeros(0, bool)
    s = np.arange(-half_px, half_px + 1e-9, step_px)
    x = points[:, :1] + s[None] * outward[:, :1]
    y = points[:, 1:] + s[None] * outward[:, 1:]
    profile = cv2.remap(channel, x.astype(np.float32), y.astype(np.float32), cv2.INTER_LINEAR)
    grad = np.gradient(profile, step_px, axis=1)
    k = np.clip(np.argmax(grad, axis=1), 1, len(s) - 2)
    rows = np.arange(len(points))
    before, peak, after = grad[rows, k - 1], grad[rows, k], grad[rows, k + 1]
    curvature = before - 2.0 * peak + after
    interior = (np.argmax(grad, axis=1) == k) & (peak > min_step) & (curvature < -1e-9)
    if min_sharpness > 0:
        near, far = int(round(1.5 / step_px)), int(round(4.0 / step_px))
        last = len(s) - 1

        def rise(reach: int) -> NDArray[np.float64]:
            return (profile[rows, np.minimum(k + reach, last)]
                    - profile[rows, np.maximum(k - reach, 0)])

        interior &= rise(near) >= min_sharpness * np.maximum(rise(far), 1e-6)
    shift = np.zeros(len(points))
    shift[interior] = 0.5 * (before - after)[interior] / curvature[interior]
    offset = s[k] + np.clip(shift, -0.5, 0.5) * step_px
    return (points + offset[:, None] * outward)[interior], interior


def straight_edges(points: NDArray[np.float64], normals: NDArray[np.float64],
                   rng: np.random.Generator, tolerance: float, min_points: int, most: int = 6,
                   tries: int = 300, max_gap: float = 8.0) -> list[StraightEdge]:
    """Sequential RANSAC: up to ``most`` straight edges, largest first.

    Args:
        points: (k, 2) edge points, pixels.
        normals: (k, 2) unit normals of the outline at each point, pointing outwards.
        rng: Random generator (the lines tried).
        tolerance: Largest distance of a point from its line, pixels.
        min_points: Fewest points of an edge.
        most: Most edges.
        tries: Point pairs tried per edge.
        max_gap: Widest gap along an edge, pixels.

    A point belongs to a line when it is within ``tolerance`` of it and its outline's normal
    is within 30 deg of the line's, on the same side; an edge's points are one unbroken run
    (gaps of at most ``max_gap`` pixels): another structure's edge that happens to lie in
    line further on is not the same edge.
    """
    found: list[StraightEdge] = []
    free = np.ones(len(points), bool)
    cos_limit = math.cos(math.radians(30.0))
    for _ in range(most):
        idx = np.flatnonzero(free)
        if len(idx) < min_points:
            break
        pick = rng.choice(idx, size=(tries, 2))
        d = points[pick[:, 1]] - points[pick[:, 0]]
        length = np.hypot(d[:, 0], d[:, 1])
        pick, d, length = pick[length >= 4.0], d[length >= 4.0], length[length >= 4.0]
        if not len(pick):
            break
        normal_t = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None]
        normal_t *= np.sign(np.einsum("ij,ij->i", normal_t, normals[pick[:, 0]]) + 1e-12)[:, None]
        # (tries, k): each tried line's inliers among the free points
        offset = np.einsum("ij,ij->i", normal_t, points[pick[:, 0]])
        off = np.abs(normal_t @ points.T - offset[:, None])
        members = (off <= tolerance) & free[None] & (normal_t @ normals.T >= cos_limit)
        sampled = members[int(members.sum(axis=1).argmax())]
        if sampled.sum() < min_points:
            break
        best, normal = sampled, normal_t[int(members.sum(axis=1).argmax())]
        for _ in range(2):  # least squares on the inliers, then the inliers of that line
            vx, vy, x0, y0 = cv2.fitLine(points[best].astype(np.float32), cv2.DIST_L2, 0,
                                         0.01, 0.01).ravel()
            normal = np.array([-vy, vx], np.float64)
            if normal @ normals[best].sum(axis=0) < 0:
                normal = -normal
            near = (np.abs((points - [x0, y0]) @ normal) <= tolerance) & free \
                & (normals @ normal >= cos_limit)
            best = _longest_run(points, near, np.array([vx, vy], np.float64), max_gap)
            if best.sum() < min_points:  # the refit lost the line
                break
        if best.sum() >= min_points:
            found.append(StraightEdge(points[best], normal))
            free &= ~best
        else:  # the points that led to it are spent all the same
            free &= ~(best | sampled)
    return found


def _longest_run(points: NDArray[np.float64], members: NDArray[np.bool_],
                 direction: NDArray[np.float64], max_gap: float) -> NDArray[np.bool_]:
    """``members`` cut down to its longest run along ``direction`` without a wider gap."""
    idx = np.flatnonzero(members)
    if len(idx) < 2:
        return members
    order = idx[np.argsort(points[idx] @ direction)]
    t = points[order] @ direction
    breaks = np.flatnonzero(np.diff(t) > max_gap)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks + 1, [len(order)]])
    k = int(np.argmax(ends - starts))
    out = np.zeros_like(members)
    out[order[starts[k]:ends[k]]] = True
    return out
