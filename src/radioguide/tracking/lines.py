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

__all__ = ["FeatureLine", "axis_direction", "group_lines", "units_beside_pairs"]


@dataclass
class FeatureLine:
    """Collinear features of one kind, ordered along the axis direction.

    Attributes:
        kind: ``"dot"`` or ``"vertex"``.
        points: (N, 2) the points, ordered along the axis direction.
        steps: (N,) row index of each point relative to the first (gaps skip rows).
        offset: Signed distance of the line from the reference point across the axis, px.
    """

    kind: str
    points: NDArray[np.float64]
    steps: NDArray[np.intp]
    offset: float


def _merge_duplicates(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Merge detections much closer to each other than the typical spacing.

    One feature is sometimes found twice (e.g. by the blob detector at two thresholds).
    """
    if len(points) < 3:
        return points
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.fill_diagonal(d, np.inf)
    typical = float(np.median(d.min(1)))
    keep = np.ones(len(points), bool)
    out = points.copy()
    for i in range(len(points)):
        if not keep[i]:
            continue
        close = np.nonzero(keep & (d[i] < 0.4 * typical))[0]
        if close.size:
            group = np.concatenate([[i], close])
            out[i] = points[group].mean(0)
            keep[close] = False
    return out[keep]


def _gap_steps(gaps: NDArray[np.float64]) -> NDArray[np.intp]:
    """Rows spanned by each gap (2 where a feature was missed), robust to perspective.

    Perspective makes the spacing change steadily along a line, so each gap is compared with
    the spacing on either side of it (on each side the smaller of the two nearest gaps, which
    may themselves skip a row), averaged over the two sides: across a long gap, the jaws of the
    grasper over five rows of the strip, the spacing grew from 15 to 23 px on one phantom view,
    and the smaller side alone counted 8 rows for 6.
    """
    n = len(gaps)
    out = np.ones(n, dtype=np.intp)
    for i in range(n):
        sides = [float(side.min()) for side in (gaps[max(0, i - 2):i], gaps[i + 1:i + 3])
                 if side.size]
        local = float(np.mean(sides)) if sides else float(gaps[i])
        out[i] = max(1, round(gaps[i] / local))
    return out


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
                ref: NDArray[np.float64], min_points: int = 3, max_angle_deg: float = 30.0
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
    points = _merge_duplicates(points)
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
    groups = [np.array([i for i in range(n) if find(i) == root]) for root in
              {find(i) for i in range(n)}]
    groups = _merge_fragments(points, groups, axis, normal)
    lines: list[FeatureLine] = []
    for idx in groups:
        line = _clean_line(points, idx, kind, axis, normal, ref, min_points)
        if line is not None:
            lines.append(line)
    return lines


def _clean_line(points: NDArray[np.float64], idx: NDArray[np.intp], kind: str,
                axis: NDArray[np.float64], normal: NDArray[np.float64], ref: NDArray[np.float64],
                min_points: int) -> FeatureLine | None:
    """Order a chain along the axis, drop points off its line or too close to a neighbour."""
    if len(idx) < min_points:
        return None
    idx = idx[np.argsort((points[idx] - ref) @ axis)]
    across = (points[idx] - ref) @ normal
    unit = float(np.median(np.linalg.norm(np.diff(points[idx], axis=0), axis=1)))
    if unit <= 0:
        return None
    on_line = np.abs(across - np.median(across)) <= 0.3 * unit + 1.0
    idx = idx[on_line]
    keep = [0] if len(idx) else []
    for k in range(1, len(idx)):  # a point much closer than the pitch is a duplicate
        if np.linalg.norm(points[idx[k]] - points[idx[keep[-1]]]) >= 0.4 * unit:
            keep.append(k)
    idx = idx[keep]
    if len(idx) < min_points:
        return None
    pts = points[idx]
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    steps = np.concatenate([[0], np.cumsum(_gap_steps(gaps))])
    off = float(np.mean((pts - ref) @ normal))
    return FeatureLine(kind, pts, steps.astype(np.intp), off)


def _merge_fragments(points: NDArray[np.float64], groups: list[NDArray[np.intp]],
                     axis: NDArray[np.float64], normal: NDArray[np.float64]
                     ) -> list[NDArray[np.intp]]:
    """Join chains that are pieces of one line (a feature missed or occluded between them).

    Two chains are joined when each one's fitted line passes within a third of its spacing of
    the other's points and they do not overlap along the axis.
    """
    groups = [g for g in groups if len(g) >= 2]
    merged = True
    while merged:
        merged = False
        for a in range(len(groups)):
            for b in range(a + 1, len(groups)):
                ga, gb = groups[a], groups[b]
                pa, pb = points[ga], points[gb]
                spacing = min(_spacing(pa, axis), _spacing(pb, axis))
                ta, tb = pa @ axis, pb @ axis
                if min(ta.max(), tb.max()) >= max(ta.min(), tb.min()):
                    continue  # they overlap along the axis: side by side, not in a row
                if (abs(float(np.mean(pa @ normal) - np.mean(pb @ normal))) < 0.33 * spacing
                        and _collinear(np.vstack([pa, pb]), 0.33 * spacing)):
                    groups[a] = np.concatenate([ga, gb])
                    del groups[b]
                    merged = True
                    break
            if merged:
                break
    return groups


def _spacing(pts: NDArray[np.float64], axis: NDArray[np.float64]) -> float:
    t = np.sort(pts @ axis)
    return float(np.median(np.diff(t))) if len(t) > 1 else np.inf


def _collinear(pts: NDArray[np.float64], tol: float) -> bool:
    centred = pts - pts.mean(0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return bool(np.abs(centred @ vt[1]).max() < tol)


def units_beside_pairs(dots: NDArray[np.float64], vertices: NDArray[np.float64],
                       axis: NDArray[np.float64], ref: NDArray[np.float64],
                       lines: list[FeatureLine], min_long: int = 5, most: int = 3
                       ) -> list[tuple[FeatureLine, FeatureLine]]:
    """Units of a well-seen line and a neighbour of which only two features were found.

    A far probe's dots vanish under a streak, glare or smoke while its vertex line stays (or
    the other way round): one line alone is collinear and poses nothing, but two features of
    the other kind beside it span the unit's plane.

    Args:
        dots: (N, 2) detected dots.
        vertices: (M, 2) detected vertices.
        axis: (2,) unit axis direction in the image.
        ref: (2,) reference point of the lines' offsets.
        lines: The lines of at least three features (:func:`group_lines`).
        min_long: Features the well-seen line needs.
        most: Units returned at most, those with the most features first.

    Returns:
        ``(a, b)`` pairs ordered by offset across the axis, as neighbouring lines are; no other
        line lies between the two.
    """
    pairs = [ln for ln in (group_lines(dots, "dot", axis, ref, min_points=2)
                           + group_lines(vertices, "vertex", axis, ref, min_points=2))
             if len(ln.points) == 2]
    units: list[tuple[FeatureLine, FeatureLine]] = []
    for long in (ln for ln in lines if len(ln.points) >= min_long):
        for p in pairs:
            lo, hi = sorted((p.offset, long.offset))
            if p.kind != long.kind and not any(lo < ln.offset < hi for ln in lines):
                units.append((long, p) if p.offset > long.offset else (p, long))
    return sorted(units, key=lambda ab: -(len(ab[0].points) + len(ab[1].points)))[:most]
