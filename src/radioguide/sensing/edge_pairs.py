"""The cylinders that pairs of straight silhouette edges bound, and which of them is the probe.

Steps 2-5 of :mod:`radioguide.sensing.silhouette` for one candidate region: its straight edges,
the cylinder of the probe's radius that each pair of edges facing apart bounds, the checks that
catch a leaking mask, and which of two pairs that share an edge gives way.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.sensing.cylinder_image import (
    along_axis,
    band_fill,
    edge_plane,
    least_edge_extent,
    rim_shares,
    tangent_axis,
    undistort_px,
)
from radioguide.sensing.edge_lines import (
    StraightEdge,
    edge_steps,
    outline,
    outward_normals,
    straight_edges,
)
from radioguide.sensing.silhouette_types import SilhouetteAxis, SilhouetteConfig

__all__ = ["EdgePair", "gives_way", "passing_pairs", "step_channels"]


@dataclass(frozen=True)
class EdgePair:
    """A pair of edges that passed the checks, about one candidate region."""

    region: int
    a: StraightEdge
    b: StraightEdge
    result: SilhouetteAxis
    tissue_beyond: tuple[float, float]  # per edge, the share of its points with tissue beyond

    @property
    def score(self) -> float:
        """The shorter edge's point count."""
        return float(min(len(self.a.points), len(self.b.points)))


def passing_pairs(k: int, channels: tuple[NDArray[np.float32], NDArray[np.float32]],
                   region: NDArray[np.bool_], core: NDArray[np.bool_],
                   neutral: NDArray[np.bool_], camera: PinholeCamera, cfg: SilhouetteConfig,
                   n: int, rng: np.random.Generator, reasons: list[str]) -> list[EdgePair]:
    """The pairs of edges about candidate region ``k`` that pass the checks.

    The reasons the other pairs fail are added to ``reasons``.
    """
    lines = _edge_lines(channels, region, core, cfg, rng)
    pairs = [(a, b) for i, a in enumerate(lines) for b in lines[i + 1:] if _facing(a, b)]
    if not pairs:
        reasons.append("no two straight edges facing each other")
        return []
    contour = outline(region)
    core_px, region_px = _sampled(core, 2000), _sampled(region, 3000)
    not_tissue = region | neutral
    passed = []
    for a, b in pairs:
        middle = 0.5 * (a.points.mean(axis=0) + b.points.mean(axis=0))
        inside = np.append(undistort_px(middle[None], camera)[0], 1.0)
        n1, n2 = edge_plane(a.points, camera, inside), edge_plane(b.points, camera, inside)
        result = _check_pair(a.points, b.points, n1, n2, region, not_tissue, contour,
                             core_px, region_px, camera, cfg, n)
        if result.found:
            passed.append(EdgePair(k, a, b, result, (_tissue_beyond(a, not_tissue),
                                                  _tissue_beyond(b, not_tissue))))
        else:
            reasons.append(result.reason)
    return passed


def _tissue_beyond(edge: StraightEdge, not_tissue: NDArray[np.bool_], reach_px: float = 3.0
                   ) -> float:
    """The share of an edge's points with tissue ``reach_px`` beyond them (outwards)."""
    h, w = not_tissue.shape
    p = np.round(edge.points + reach_px * edge.outward).astype(int)
    inside = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    if not inside.any():
        return 1.0
    return float(1.0 - not_tissue[p[inside, 1], p[inside, 0]].mean())


def _same_edge(e: StraightEdge, f: StraightEdge) -> bool:
    """Whether two edges (perhaps found about different regions) are one line of the image.

    Facing the same way, with most of the shorter's points within a pixel of the longer's line.
    """
    if e is f:
        return True
    if float(e.outward @ f.outward) < 0.95:
        return False
    short, long_ = (e, f) if len(e.points) <= len(f.points) else (f, e)
    vx, vy, x0, y0 = cv2.fitLine(long_.points.astype(np.float32), cv2.DIST_L2, 0, 0.01,
                                 0.01).ravel()
    offset = np.abs((short.points[:, 0] - x0) * -vy + (short.points[:, 1] - y0) * vx)
    return bool(np.mean(offset <= 1.0) >= 0.5)


def gives_way(pair: EdgePair, other: EdgePair) -> bool:
    """Whether ``pair`` gives way to ``other``, another width of the same probe.

    The two share one edge (the same line of the image, perhaps found about another region).
    In this order, the first that tells them apart decides: ``pair`` gives way when its rims
    lie less on the probe; when more of the dark core lies beside it; when its other edge has
    hardly any tissue beyond it and ``other``'s has (so that two pairs never both give way).
    """
    if pair is other:
        return False
    shared = [(i, j) for i, e in enumerate((pair.a, pair.b))
              for j, f in enumerate((other.a, other.b)) if _same_edge(e, f)]
    if len(shared) != 1:
        return False
    mine, theirs = 1 - shared[0][0], 1 - shared[0][1]
    p, o = pair.result, other.result
    if abs(p.rim_fill - o.rim_fill) > 0.05:
        return p.rim_fill < o.rim_fill
    if max(p.core_beside, o.core_beside) > 0.03 and abs(p.core_beside - o.core_beside) > 0.03:
        return p.core_beside > o.core_beside
    return pair.tissue_beyond[mine] <= 0.1 and other.tissue_beyond[theirs] >= 0.5


def _facing(a: StraightEdge, b: StraightEdge) -> bool:
    """Whether two edges can be a cylinder's two sides: facing apart, each inside the other."""
    if a.outward @ b.outward > -0.5:
        return False
    ca, cb = a.points.mean(axis=0), b.points.mean(axis=0)
    return bool((cb - ca) @ a.outward < 0 and (ca - cb) @ b.outward < 0)


def _sampled(mask: NDArray[np.bool_], most: int) -> NDArray[np.float64]:
    """(k, 2) pixels (x, y) of a mask, every few taken so that there are about ``most``."""
    ys, xs = np.nonzero(mask)
    stride = max(1, len(xs) // most)
    return np.column_stack([xs[::stride], ys[::stride]]).astype(np.float64)


def step_channels(rgb: NDArray[np.uint8]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The channels edges are found on: the tissue's redness ``R - G`` and the brightness.

    Both of the image smoothed by a 1 px Gaussian.
    """
    img = cv2.GaussianBlur(np.ascontiguousarray(rgb), (0, 0), 1.0).astype(np.float32)
    return (np.ascontiguousarray(img[..., 0] - img[..., 1]),
            (img[..., 0] + img[..., 1] + img[..., 2]) / 3.0)


def _edge_lines(channels: tuple[NDArray[np.float32], NDArray[np.float32]],
                region: NDArray[np.bool_], core: NDArray[np.bool_], cfg: SilhouetteConfig,
                rng: np.random.Generator) -> list[StraightEdge]:
    """The straight edges about the probe, up to six.

    Edge points come from two outlines, each searched across the outline (along its local
    normal) on the channel that steps there: the region's (the tissue's redness ``R - G``
    rises outwards) and the dark core's (the brightness rises outwards: where a grey grasper
    lies beside the probe, the region takes it in but the core stops at the probe's edge).
    """
    h, w = region.shape
    points, normals = [], []
    for mask, channel, sharpness in ((region, channels[0], 0.0), (core, channels[1], 0.6)):
        if mask.sum() < 50:
            continue
        c = outline(mask)
        outward = outward_normals(c, mask)
        keep = (c[:, 0] > 2) & (c[:, 1] > 2) & (c[:, 0] < w - 3) & (c[:, 1] < h - 3)
        found, which = edge_steps(channel, c[keep], outward[keep], cfg.min_step, sharpness)
        points.append(found)
        normals.append(outward[keep][which])
    if not points:
        return []
    return straight_edges(np.concatenate(points), np.concatenate(normals), rng,
                          cfg.line_tolerance_px, cfg.min_edge_points)


def _check_pair(a: NDArray[np.float64], b: NDArray[np.float64], n1: NDArray[np.float64],
                n2: NDArray[np.float64], region: NDArray[np.bool_],
                not_tissue: NDArray[np.bool_], contour: NDArray[np.float64],
                core_px: NDArray[np.float64], region_px: NDArray[np.float64],
                camera: PinholeCamera, cfg: SilhouetteConfig, n: int) -> SilhouetteAxis:
    """The cylinder of one pair of edges, or why it is not the probe.

    ``not_tissue``: the region and the neutral (grey or dark, not red) pixels beside it, which
    the probe's rims must lie on (the region is opened and can miss a lit strip of the probe).
    """
    none = np.full((n, 2), np.nan)
    q, u, distance = tangent_axis(n1, n2, cfg.radius_mm)
    if not cfg.distance_mm[0] <= distance <= cfg.distance_mm[1]:
        return SilhouetteAxis(False, none, reason="edges imply an implausible distance")
    fill = band_fill(a, b, region)
    if fill < cfg.min_fill:
        return SilhouetteAxis(False, none, fill=fill, reason="the region does not fill the band")
    s_core, off_core = along_axis(core_px, camera, q, u, sort=False)
    if len(core_px) and np.mean(off_core <= 1.15 * cfg.radius_mm) < 0.5:
        return SilhouetteAxis(False, none, fill=fill,
                              reason="the dark core lies outside the cylinder")
    # the straight edges run along the body only: their extent on the 3D axis (a few points
    # where a grasper's edge runs on in line are not counted), as short as half a pixel of
    # each edge's direction allows (far off, the axis's tilt rests on less)
    e_lo, e_hi = np.percentile(along_axis(np.concatenate([a, b]), camera, q, u)[0], [3, 97])
    if e_hi - e_lo > 1.15 * cfg.length_mm and least_edge_extent(
            a, b, n1, n2, camera, cfg.radius_mm, 0.5) > 1.15 * cfg.length_mm:
        return SilhouetteAxis(False, none, fill=fill, reason="straight edges longer than the probe")
    # the axis's ends: the region's outline (not where the image border cuts it) whose rays
    # pass through the cylinder, within a diameter of the edges' extent (not a grasper's shaft
    # or the cable beyond the probe's back)
    h, w = region.shape
    cut = (contour[:, 0] <= 1) | (contour[:, 1] <= 1) | (contour[:, 0] >= w - 2) \
        | (contour[:, 1] >= h - 2)
    along, off = along_axis(contour[~cut], camera, q, u, sort=False)
    near = (off <= 1.25 * cfg.radius_mm) & (along >= e_lo - 2.0 * cfg.radius_mm) \
        & (along <= e_hi + 2.0 * cfg.radius_mm)
    lo, hi = (float(along[near].min()), float(along[near].max())) if near.any() \
        else (float(e_lo), float(e_hi))
    lo, hi = min(lo, float(e_lo)), max(hi, float(e_hi))
    if not cut.any() and hi - lo < 0.6 * cfg.length_mm:
        return SilhouetteAxis(False, none, fill=fill,
                              reason="the whole probe in view is shorter than the probe")
    # the dark core beside the cylinder along its length (see ``core_beside``)
    along_body = (s_core >= lo + cfg.radius_mm) & (s_core <= hi - cfg.radius_mm)
    core_beside = float(np.mean(off_core[along_body] > 1.15 * cfg.radius_mm)) \
        if along_body.sum() >= 20 else 0.0
    ends = np.array([q + lo * u, q + hi * u])
    pixels = cv2.projectPoints(ends, np.zeros(3), np.zeros(3), camera.K,
                               camera.dist)[0].reshape(-1, 2)
    border = [min(x, y, w - 1 - x, h - 1 - y) for x, y in pixels]
    back, tip = (ends[0], ends[1]) if border[0] <= border[1] else (ends[1], ends[0])
    fractions = np.linspace(0.0, 1.0, n)[:, None]
    points = cv2.projectPoints(back + fractions * (tip - back), np.zeros(3), np.zeros(3),
                               camera.K, camera.dist)[0].reshape(-1, 2)
    direction = (tip - back) / np.linalg.norm(tip - back)
    # edge points come about one per pixel of outline: their count over the visible axis's
    # length is the share of each side that a straight edge was seen along
    seen = min(len(a), len(b)) / max(float(np.linalg.norm(points[-1] - points[0])), 1.0)
    # the share of the region this cylinder explains (a region that took in a dark fold or an
    # instrument is explained in part; a region that is not a probe, hardly)
    s_r, off_r = along_axis(region_px, camera, q, u, sort=False)
    explained = float(np.mean((off_r <= 1.15 * cfg.radius_mm) & (s_r >= lo - cfg.radius_mm)
                              & (s_r <= hi + cfg.radius_mm)))
    quality = float(np.clip(seen, 0.0, 1.0)) * fill * explained
    whole = not cut.any() and 0.75 * cfg.length_mm <= hi - lo <= cfg.length_mm \
        + 4.0 * cfg.radius_mm
    rim = rim_shares(not_tissue, camera, q, u, lo, hi, cfg.radius_mm, margin_mm=cfg.radius_mm)
    return SilhouetteAxis(True, points.astype(np.float64), q, direction, distance,
                          (a, b), fill, quality, whole, rim_fill=min(rim) if rim else 1.0,
                          core_beside=core_beside)
