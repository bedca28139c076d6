"""Group detected marker features into the marker's lines.

The features of one line are images of points evenly spaced on a generator of the cylinder,
which is a straight 3D line, so they are collinear in an undistorted image and each one's
nearest neighbours of the same kind are its neighbours on the line (the axial pitch is smaller
than the spacing between lines of the same kind). Links between near neighbours that run along
the dominant (axis) direction are joined into chains, and chains are split where they branch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["FeatureLine", "axis_direction", "group_lines"]


@dataclass
class FeatureLine:
    """Collinear features of one kind, ordered along the axis direction.

    Attributes:
        kind: ``"dot"`` or ``"vertex"``.
        indices: Indices into the detection array, ordered along ``direction``.
        points: (N, 2) the points, in the same order.
        steps: (N,) row index of each point relative to the first (gaps skip rows).
        offset: Signed distance of the line from the reference point across the axis, px.
    """

    kind: str
    indices: NDArray[np.intp]
    points: NDArray[np.float64]
    steps: NDArray[np.intp]
    offset: float


def axis_direction(points: list[NDArray[np.float64]]) -> NDArray[np.float64] | None:
    """Dominant direction of nearest-neighbour links (the probe axis in the image), unit (2,).

    Args:
        points: Arrays of (N, 2) points, one per feature kind (links stay within a kind).

    Returns:
        The direction, or None with fewer than two links.
    """
    acc = np.zeros(2)
    for pts in points:
        if len(pts) < 2:
            continue
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        np.fill_diagonal(d, np.inf)
        j = d.argmin(1)
        v = pts[j] - pts
        ang = np.arctan2(v[:, 1], v[:, 0])
        acc += np.array([np.cos(2 * ang).sum(), np.sin(2 * ang).sum()])
    if not np.any(acc):
        return None
    a = 0.5 * np.arctan2(acc[1], acc[0])
    return np.array([np.cos(a), np.sin(a)])


def group_lines(points: NDArray[np.float64], kind: str, axis: NDArray[np.float64],
                ref: NDArray[np.float64], min_points: int = 3, max_angle_deg: float = 20.0
                ) -> list[FeatureLine]:
    """Chain same-kind features into lines along ``axis``.

    Args:
        points: (N, 2) feature positions.
        kind: Their kind.
        axis: (2,) unit axis direction in the image.
        ref: (2,) reference point for the across-axis offsets.
        min_points: Smallest line kept.
        max_angle_deg: Largest angle between a link and the axis.

    Returns:
        The lines (unordered across the axis).
    """
    n = len(points)
    if n < min_points:
        return []
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.fill_diagonal(d, np.inf)
    v = points[None] - points[:, None]
    cos = np.abs(v @ axis) / np.maximum(d, 1e-9)
    along = cos >= np.cos(np.deg2rad(max_angle_deg))
    nn_along = np.where(along, d, np.inf).min(1)
    limit = 2.6 * np.minimum(nn_along[:, None], nn_along[None])  # bridges one missed feature
    link = along & (d <= limit) & np.isfinite(limit)
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in zip(*np.nonzero(np.triu(link)), strict=True):
        parent[find(i)] = find(j)
    normal = np.array([-axis[1], axis[0]])
    lines: list[FeatureLine] = []
    for root in {find(i) for i in range(n)}:
        idx = np.array([i for i in range(n) if find(i) == root])
        if len(idx) < min_points:
            continue
        t = (points[idx] - ref) @ axis
        idx = idx[np.argsort(t)]
        pts = points[idx]
        gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        unit = np.median(gaps)
        if unit <= 0:
            continue
        rel = gaps / unit
        if np.any(rel < 0.5):  # two lines merged or a duplicate: keep it out
            continue
        steps = np.concatenate([[0], np.cumsum(np.maximum(1, np.round(rel)).astype(int))])
        off = float(np.mean((pts - ref) @ normal))
        resid = (pts - ref) @ normal - off
        if np.abs(resid).max() > 0.35 * unit + 1.0:
            continue
        lines.append(FeatureLine(kind, idx, pts, steps.astype(np.intp), off))
    return lines
