"""The probe's axis in the image (thesis ch. 7): segment the probe, fit its axis, sample it.

- :func:`dark_probe_mask`: the classical segmenter for the plain black probe of the Jerry /
  Coffbee rig: dark, unsaturated pixels (HSV value below a threshold), cleaned by morphology; the
  largest connected blob is the probe. A learned segmenter (a U-Net, ``radioguide seg``) can
  replace it by passing its mask to :func:`axis_points`.
- :func:`axis_points`: PCA of the mask's pixels gives a first axis (the thesis's method); it is
  then refined as the bisector of the two straight silhouette edges (a line fitted to each long
  side of the contour, its middle 80 %, off the image border), because the silhouette of a
  cylinder in perspective, with its front face, is not symmetric about its principal axis:
  on phantom probe masks the bisector is within 2 px of the exact projected axis on 23 of 30
  random views (median 0.45 px) where PCA is on 16 (median 1.6 px). ``n`` points (50 in the
  thesis) are sampled evenly between the two ends of the blob along it, ordered from the back
  of the probe (the end nearer the image border, where the probe enters the view) to the
  tip, in (x, y) pixels.
- :func:`read_axis_file` / :func:`write_axis_file`: the public release's format, one
  ``row col`` pair per line, unordered; the reader returns (x, y) and orders the points.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.utils.atomic import write_text_atomic

__all__ = ["axis_points", "colour_cues", "dark_blobs", "dark_probe_mask", "dark_probe_masks",
           "open_to_thickness", "order_axis_points", "read_axis_file", "write_axis_file"]


def dark_probe_mask(rgb: NDArray[np.uint8], max_value: int = 90, max_redness: float = 0.2,
                    min_area_px: int = 200) -> NDArray[np.bool_]:
    """The dark probe's pixels, or an empty mask when there is none.

    On the image smoothed over a few pixels (sensor noise averages out): dark (HSV value at most
    ``max_value``) and grey (``(R - G) / V`` at most ``max_redness``: tissue, even in a vignetted
    corner, stays red) pixels; the largest blob; then an opening
    whose size follows the blob's own thickness (the distance-transform maximum, the probe's
    radius in pixels) removes what is much thinner than the probe: its cable and the grasper.

    Args:
        rgb: (H, W, 3) uint8 image under the laparoscope light (laser off).
        max_value: Largest HSV value of a probe pixel.
        max_redness: Largest (R - G) / V of a probe pixel.
        min_area_px: Smallest blob accepted as the probe.
    """
    found = dark_probe_masks(rgb, max_value, max_redness, min_area_px, most=1)
    return found[0] if found else np.zeros(rgb.shape[:2], bool)


def colour_cues(rgb: NDArray[np.uint8]
                ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """HSV value, redness ``(R - G) / V`` and saturation of the smoothed image.

    Smoothed over a few pixels (7 x 7 Gaussian, sigma 2) so that sensor noise averages out.

    Args:
        rgb: (H, W, 3) uint8 image.

    Returns:
        (H, W) float32 each: value (0-255), redness and saturation (0-1).

    Raises:
        DataError: If ``rgb`` is not H x W x 3.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise DataError(f"expected an H x W x 3 RGB image, got shape {rgb.shape}")
    img = cv2.GaussianBlur(np.ascontiguousarray(rgb), (7, 7), 2.0).astype(np.float32)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    value = np.maximum(np.maximum(r, g), b)  # (a reduction over the last axis is 25x slower)
    safe = np.maximum(value, 1.0)
    saturation = (value - np.minimum(np.minimum(r, g), b)) / safe
    return value, (r - g) / safe, saturation


def dark_probe_masks(rgb: NDArray[np.uint8], max_value: int = 90, max_redness: float = 0.2,
                     min_area_px: int = 200, most: int = 4) -> list[NDArray[np.bool_]]:
    """Up to ``most`` dark blobs, largest first, each as :func:`dark_probe_mask` makes one.

    The largest dark blob is not always the probe: a dark fold or cavity beside it can be
    larger. A method that can tell the probe (:func:`radioguide.sensing.silhouette_axis`) tries
    each.
    """
    value, redness, _ = colour_cues(rgb)
    return dark_blobs(value, redness, max_value, max_redness, min_area_px, most)


def dark_blobs(value: NDArray[np.float32], redness: NDArray[np.float32], max_value: float = 90,
               max_redness: float = 0.2, min_area_px: int = 200, most: int = 4
               ) -> list[NDArray[np.bool_]]:
    """:func:`dark_probe_masks` from the image's :func:`colour_cues` (already computed).

    Args:
        value: (H, W) HSV value.
        redness: (H, W) ``(R - G) / V``.
        max_value: Largest value of a probe pixel.
        max_redness: Largest redness of a probe pixel.
        min_area_px: Smallest blob accepted.
        most: Most blobs.
    """
    dark = ((value <= max_value) & (redness <= max_redness)).astype(np.uint8)
    dark = cv2.morphologyEx(dark, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(dark, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = 1 + np.argsort(-areas, kind="stable")
    out: list[NDArray[np.bool_]] = []
    for label in order[areas[order - 1] >= min_area_px][:most]:
        probe = _largest(open_to_thickness((labels == label).astype(np.uint8)), min_area_px)
        if probe is not None:
            out.append(probe.astype(bool))
    return out


def open_to_thickness(blob: NDArray[np.uint8], factor: float = 1.2) -> NDArray[np.uint8]:
    """``blob`` opened with a disc ``factor`` times its own radius.

    The radius is the blob's distance-transform maximum: what is much thinner than the blob's
    thickest part (a cable, a grasper) goes.

    Args:
        blob: (H, W) uint8 0/1 mask.
        factor: Disc diameter over the blob's radius.
    """
    # the image border bounds the blob too (a blob filling the image has no zero pixel, and the
    # distance transform then gives FLT_MAX)
    bordered = cv2.copyMakeBorder(blob, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    radius = float(cv2.distanceTransform(bordered, cv2.DIST_L2, 5).max())
    size = max(3, int(round(factor * radius)) | 1)
    return cv2.morphologyEx(blob, cv2.MORPH_OPEN,
                            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))


def _largest(mask: NDArray[np.uint8], min_area_px: int) -> NDArray[np.uint8] | None:
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < min_area_px:
        return None
    return (labels == best).astype(np.uint8)


def order_axis_points(points_xy: NDArray[np.floating], width: int, height: int
                      ) -> NDArray[np.float64]:
    """Order points along their principal direction, from the end nearer the image border.

    Args:
        points_xy: (N, 2) pixels (x, y), in any order.
        width: Image width.
        height: Image height.

    Returns:
        (N, 2) the same points, back of the probe first.
    """
    p = np.asarray(points_xy, dtype=np.float64)
    centre = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - centre, full_matrices=False)
    t = (p - centre) @ vt[0]
    p = p[np.argsort(t)]

    def border_distance(q: NDArray[np.float64]) -> float:
        return float(min(q[0], q[1], width - 1 - q[0], height - 1 - q[1]))

    return p if border_distance(p[0]) <= border_distance(p[-1]) else p[::-1].copy()


def _edge_bisector(mask: NDArray[np.bool_], centre: NDArray[np.float64],
                   direction: NDArray[np.float64], length: float
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """A point on and the direction of the bisector of the silhouette's two long edges."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    c = max(contours, key=len).reshape(-1, 2).astype(np.float64)
    h, w = mask.shape
    normal = np.array([-direction[1], direction[0]])
    along, across = (c - centre) @ direction, (c - centre) @ normal
    on_border = (c[:, 0] <= 1) | (c[:, 1] <= 1) | (c[:, 0] >= w - 2) | (c[:, 1] >= h - 2)
    keep = (np.abs(along) < 0.4 * length) & ~on_border
    edges = []
    for side in (across > 0, across < 0):
        pts = c[keep & side]
        if len(pts) < 5:
            return None
        vx, vy, x0, y0 = cv2.fitLine(pts.astype(np.float32), cv2.DIST_HUBER, 0, 0.01,
                                     0.01).ravel()
        v = np.array([vx, vy], np.float64)
        edges.append((np.array([x0, y0], np.float64), v if v @ direction > 0 else -v))
    (p1, v1), (p2, v2) = edges
    bisector = (v1 + v2) / np.linalg.norm(v1 + v2)
    a = np.column_stack([v1, -v2])
    point = p1 + np.linalg.solve(a, p2 - p1)[0] * v1 if abs(np.linalg.det(a)) > 1e-6 \
        else (p1 + p2) / 2
    return point + ((centre - point) @ bisector) * bisector, bisector


def axis_points(mask: NDArray[np.bool_], n: int = 50) -> NDArray[np.float64]:
    """``n`` points on the probe's axis, back to tip, (x, y); NaN rows if the mask is empty.

    Args:
        mask: (H, W) probe pixels.
        n: Number of points.
    """
    ys, xs = np.nonzero(mask)
    if len(xs) < 10:
        return np.full((n, 2), np.nan)
    p = np.column_stack([xs, ys]).astype(np.float64)
    centre = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - centre, full_matrices=False)
    direction = vt[0]
    t = (p - centre) @ direction
    refined = _edge_bisector(mask, centre, direction, float(t.max() - t.min()))
    if refined is not None:
        centre, direction = refined
        t = (p - centre) @ direction
    ends = np.array([centre + t.min() * direction, centre + t.max() * direction])
    ordered = order_axis_points(ends, mask.shape[1], mask.shape[0])
    s = np.linspace(0.0, 1.0, n)[:, None]
    return ordered[0] + s * (ordered[1] - ordered[0])


def read_axis_file(path: str | Path, width: int, height: int, n: int = 50
                   ) -> NDArray[np.float64]:
    """Read a public-format axis file (``row col`` per line) as ordered (x, y) points.

    Raises:
        DataError: On a missing file, a malformed or NaN line, a count other than ``n``, or a
            point outside the image (each with the file and line).
    """
    p = Path(path)
    if not p.is_file():
        raise DataError(f"axis file not found: {p}")
    rows: list[tuple[float, float]] = []
    for k, line in enumerate(p.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.replace(",", " ").split()
        try:
            r, c = float(parts[0]), float(parts[1])
        except (ValueError, IndexError):
            raise DataError(f"{p}:{k}: expected 'row col', got {line!r}") from None
        if len(parts) != 2 or not (np.isfinite(r) and np.isfinite(c)):
            raise DataError(f"{p}:{k}: expected two finite numbers 'row col', got {line!r}")
        if not (0 <= c <= width - 1 and 0 <= r <= height - 1):
            raise DataError(f"{p}:{k}: point (row {r:g}, col {c:g}) is outside the "
                            f"{width} x {height} image")
        rows.append((c, r))
    if len(rows) != n:
        raise DataError(f"{p}: {len(rows)} axis points, expected {n}")
    return order_axis_points(np.array(rows), width, height)


def write_axis_file(path: str | Path, points_xy: NDArray[np.floating]) -> None:
    """Write (x, y) points in the public format (``row col`` per line), atomically."""
    p = np.asarray(points_xy, dtype=np.float64)
    write_text_atomic(path, "".join(f"{y:.3f} {x:.3f}\n" for x, y in p))
