"""The plain probe's axis from its silhouette: two straight edges and the known diameter.

The thesis (ch. 7) takes the axis as the principal direction of a segmented probe mask. A mask
is a poor ruler: under the laparoscope's light the lit side of a black cylinder is grey and a
dark threshold keeps only the unlit part, the grasper's jaws and the cable join the blob, and
a dark background beside the probe joins it too. This module measures the axis on the image
instead, with the mask only as a guide:

1. **Candidate regions** (:mod:`radioguide.sensing.probe_region`): grey pixels about each of
   the largest dark cores, opened at the probe's thickness (the largest dark blob is not
   always the probe), and the largest grey blobs (a probe lit grey all over has no dark
   core). A learned segmenter's mask can replace them.
2. **Straight edges** (:mod:`radioguide.sensing.edge_lines`): across the region's outline, the
   step of the tissue's redness ``R - G``; across the dark core's outline, a sharp step of
   brightness (where a grey grasper lies beside the probe the region takes it in, the core
   does not); sub-pixel; RANSAC lines, up to six, each facing out of the region.
3. **The cylinder** of each pair of edges facing apart: each image line back-projects to a
   plane through the camera centre tangent to the probe (undistorted with the calibration).
   The axis lies in the plane that bisects the two, at ``radius / sin(alpha)`` from the
   camera (``2 alpha`` the angle between them), along their intersection. Its image is the
   projected axis, exact in perspective (the bisector of the two image edges is not).
4. **Checks**, so that a leaking or wrong mask is caught rather than fitted: the distance must
   be plausible; the region must fill the band between the edges; most of the dark core must
   lie inside the cylinder; the straight edges, measured along the 3D axis, must not be longer
   than the probe even as short as half a pixel of each edge's direction allows (far off, the
   axis's tilt rests on less); and a region wholly in view must not be much shorter than it.
5. **The choice**: two pairs that share an edge (the same image line, about any of the
   regions) are two widths of one probe, and one gives way: the one whose rims (0.9 radius
   off the axis, all along it) lie less on probe-coloured pixels (a grasper's jaw along the
   probe, paired with its far side, makes a wider cylinder whose rim beyond the jaw lies on
   the tissue), else the one with more of the dark core beside it (the jaw's inner edge makes
   a narrower one, the probe's dark side beyond it where the jaw ends), else the one whose
   other edge has no tissue beyond it (a highlight down a lit probe). Then within a region
   the pair with the longest shorter edge; between regions a probe seen whole first (another
   black instrument's shaft is a cylinder too, but the image border cuts it), unless its
   edges are much shorter. A second probe-like cylinder elsewhere halves the quality.
6. **Smoke**: when no pair passes, the same again on the image with the smoke's veil taken
   off (the dark channel prior, :mod:`radioguide.utils.dehaze`); when that fails too, nothing
   is returned (``found`` False, with the commonest reason).

References: the tangent-plane construction of a cylinder's apparent contour, as in
R. Hartley, A. Zisserman, *Multiple View Geometry*, 2nd ed., ch. 8 (the contour generator
and back-projected planes); RANSAC, M. A. Fischler, R. C. Bolles, CACM 24(6), 1981.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.sensing.axis import colour_cues, dark_probe_masks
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
from radioguide.sensing.probe_region import probe_regions
from radioguide.utils.dehaze import dehaze

__all__ = ["SilhouetteAxis", "SilhouetteConfig", "silhouette_axis"]


@dataclass(frozen=True)
class SilhouetteConfig:
    """Settings of :func:`silhouette_axis`.

    Attributes:
        radius_mm: The probe's radius (SENSEI: 6 mm).
        length_mm: The probe body's length (SENSEI: about 35 mm).
        distance_mm: Plausible distances of the axis from the camera centre, mm.
        max_redness: Largest ``(R - G) / V`` of a probe pixel.
        max_saturation: Largest HSV saturation (0-1) of a probe pixel.
        max_value: Largest HSV value of a probe pixel (a saturated highlight is not kept).
        min_step: Smallest step of ``R - G`` per pixel across an edge (8-bit levels).
        line_tolerance_px: RANSAC inlier distance.
        min_edge_points: Fewest points on an edge line.
        min_fill: Smallest share of the band between the edges inside the region.
        seed: Seeds RANSAC (so a frame's result does not change between runs).
        dehaze: Where no pair of edges passes, try again with smoke taken off the image
            (:func:`radioguide.utils.dehaze.dehaze`): smoke lifts the probe's blacks and
            takes the colour out of the tissue.
    """

    radius_mm: float = 6.0
    length_mm: float = 35.0
    distance_mm: tuple[float, float] = (10.0, 400.0)
    max_redness: float = 0.2
    max_saturation: float = 0.35
    max_value: float = 230.0
    min_step: float = 4.0
    line_tolerance_px: float = 0.7
    min_edge_points: int = 8
    min_fill: float = 0.9
    seed: int = 0
    dehaze: bool = True


@dataclass(frozen=True)
class SilhouetteAxis:
    """The probe's axis found from its silhouette.

    Attributes:
        found: Whether an axis was found.
        points_px: (n, 2) points on the projected axis, (x, y) pixels, back of the probe (the
            end nearer the image border) to the tip; NaN when not found.
        point_cam: (3,) the point of the 3D axis nearest the camera centre, camera frame, mm.
        direction_cam: (3,) unit direction of the 3D axis, camera frame, towards the tip end.
        distance_mm: Distance of the axis from the camera centre, mm.
        edge_points: (2,) arrays (k, 2) of the edge points each side, pixels.
        fill: Share of the band between the edges inside the probe's region.
        quality: In [0, 1]: the share of the visible axis's length that the shorter edge was
            seen along, times the fill, times the share of the region inside the cylinder.
        whole: Whether the whole probe is in view: its region is not cut by the image border
            and is as long as the probe (between 0.75 and 1 + 4 radius / length of it).
        rivals: Other probe-like cylinders found elsewhere in the image (another black
            instrument); where there are any, the quality is halved.
        dehazed: Whether it was found only on the image with smoke taken off.
        reason: Why nothing was found ("" when found).
        rim_fill: The smaller share, of the two sides, of the cylinder's rims (0.9 radius off
            the axis, all along it) that lie on the probe's region or on grey or dark pixels
            beside it, not on tissue.
        core_beside: The share of the dark core's pixels along the cylinder (less a radius at
            each end) that lie outside it.
    """

    found: bool
    points_px: NDArray[np.float64]
    point_cam: NDArray[np.float64] = field(default_factory=lambda: np.full(3, np.nan))
    direction_cam: NDArray[np.float64] = field(default_factory=lambda: np.full(3, np.nan))
    distance_mm: float = math.nan
    edge_points: tuple[NDArray[np.float64], ...] = ()
    fill: float = math.nan
    quality: float = 0.0
    whole: bool = False
    rivals: int = 0
    dehazed: bool = False
    reason: str = ""
    rim_fill: float = math.nan
    core_beside: float = math.nan


def silhouette_axis(rgb: NDArray[np.uint8], camera: PinholeCamera, n: int = 50,
                    mask: NDArray[np.bool_] | None = None,
                    config: SilhouetteConfig | None = None) -> SilhouetteAxis:
    """The plain probe's axis in one image, from its two silhouette edges.

    Args:
        rgb: (H, W, 3) uint8 laser-off image.
        camera: The image's calibration (intrinsics and distortion).
        n: Number of axis points (50 in the thesis).
        mask: (H, W) the probe's pixels from another segmenter (a learned one); None: the
            candidates of :func:`~radioguide.sensing.probe_region.probe_regions`. Only a
            guide: the edges are measured on the image.
        config: Settings.

    Returns:
        The axis; ``found`` False with a reason where the checks reject every pair of edges.
    """
    cfg = config or SilhouetteConfig()
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise DataError(f"expected an H x W x 3 RGB image, got shape {rgb.shape}")
    none = np.full((n, 2), np.nan)
    if mask is not None:
        region = np.asarray(mask, bool)
        if region.shape != rgb.shape[:2]:
            raise DataError(f"mask shape {region.shape} is not the image's {rgb.shape[:2]}")
        cores = dark_probe_masks(rgb)
        dark = np.logical_or.reduce(cores) if cores else np.zeros(region.shape, bool)
        candidates = [(region, dark & region)]
    else:
        candidates = probe_regions(rgb, cfg.max_redness, cfg.max_saturation, cfg.max_value)
    rng = np.random.default_rng(cfg.seed)
    channels = _step_channels(rgb)
    value, redness, saturation = colour_cues(rgb)
    # not tissue: grey (the probe, its grasper, highlights on them) or dark, and not red
    neutral = (redness <= cfg.max_redness) & ((saturation <= cfg.max_saturation) | (value <= 90))
    reasons: list[str] = []
    passed: list[_Pair] = []
    for k, (region, core) in enumerate(candidates):
        if region.sum() < 50:
            reasons.append("no probe region")
            continue
        passed += _passing_pairs(k, channels, region, core, neutral, camera, cfg, n, rng,
                                 reasons)
    # two pairs that share an edge are two widths of one probe. A grasper's jaw along the
    # probe has straight edges too: with the probe's far side, its outer edge makes a wider
    # cylinder, whose rim beyond the jaw runs over the tissue, and its inner edge (where the
    # jaw lies over the probe) a narrower one, with the probe's dark side beside it where the
    # jaw ends. A highlight down a lit probe has a straight edge too, with the probe beyond it.
    # Such a pair gives way to one whose rims lie on the probe, with less of the dark core
    # beside it, or whose other edge has the tissue beyond it (if every pair gives way to
    # another, in a circle, all are kept).
    kept = [p for p in passed if not any(_gives_way(p, other) for other in passed)] or passed
    best_per_region: dict[int, _Pair] = {}
    for p in kept:
        if p.region not in best_per_region or p.score > best_per_region[p.region].score:
            best_per_region[p.region] = p
    found = [(p.score, p.result) for p in best_per_region.values()]
    if not found:
        reason = max(set(reasons), key=reasons.count) if reasons else "no probe region"
        if cfg.dehaze:
            again = silhouette_axis(dehaze(rgb), camera, n, mask, replace(cfg, dehaze=False))
            if again.found:
                return replace(again, dehazed=True)
        return SilhouetteAxis(False, none, reason=reason)
    # between regions: a probe seen whole and as long as it is, before one cut by the border
    # (another black instrument's shaft is a cylinder too); then the longer pair of edges (a
    # dark fold's outline has straight pieces, but short ones)
    # (a tiny whole pair, a few pixels of edge, does not outrank a well-seen probe)
    strongest = max(score for score, _ in found)
    best = max(found, key=lambda f: (f[1].whole and f[0] >= 0.25 * strongest, f[0]))[1]
    rivals = sum(not _same_axis(best, other) for _, other in found)
    if rivals:  # another probe-like cylinder elsewhere in view: the choice is doubtful
        best = replace(best, quality=0.5 * best.quality, rivals=rivals)
    return best


def _same_axis(a: SilhouetteAxis, b: SilhouetteAxis) -> bool:
    """Whether two found axes are the same line in the image (within 5 px and 3 deg)."""
    da = a.points_px[-1] - a.points_px[0]
    db = b.points_px[-1] - b.points_px[0]
    cos = abs(float(da @ db)) / max(float(np.linalg.norm(da) * np.linalg.norm(db)), 1e-9)
    normal = np.array([-da[1], da[0]]) / max(float(np.linalg.norm(da)), 1e-9)
    offset = float(np.abs((b.points_px - a.points_px[0]) @ normal).max())
    return cos >= math.cos(math.radians(3.0)) and offset <= 5.0


@dataclass(frozen=True)
class _Pair:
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


def _passing_pairs(k: int, channels: tuple[NDArray[np.float32], NDArray[np.float32]],
                   region: NDArray[np.bool_], core: NDArray[np.bool_],
                   neutral: NDArray[np.bool_], camera: PinholeCamera, cfg: SilhouetteConfig,
                   n: int, rng: np.random.Generator, reasons: list[str]) -> list[_Pair]:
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
            passed.append(_Pair(k, a, b, result, (_tissue_beyond(a, not_tissue),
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


def _gives_way(pair: _Pair, other: _Pair) -> bool:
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


def _step_channels(rgb: NDArray[np.uint8]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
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
