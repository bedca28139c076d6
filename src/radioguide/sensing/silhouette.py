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
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.sensing.axis import colour_cues, dark_probe_masks
from radioguide.sensing.edge_pairs import EdgePair, gives_way, passing_pairs, step_channels
from radioguide.sensing.probe_region import probe_regions
from radioguide.sensing.silhouette_types import SilhouetteAxis, SilhouetteConfig
from radioguide.utils.dehaze import dehaze

__all__ = ["SilhouetteAxis", "SilhouetteConfig", "silhouette_axis"]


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
    channels = step_channels(rgb)
    value, redness, saturation = colour_cues(rgb)
    # not tissue: grey (the probe, its grasper, highlights on them) or dark, and not red
    neutral = (redness <= cfg.max_redness) & ((saturation <= cfg.max_saturation) | (value <= 90))
    reasons: list[str] = []
    passed: list[EdgePair] = []
    for k, (region, core) in enumerate(candidates):
        if region.sum() < 50:
            reasons.append("no probe region")
            continue
        passed += passing_pairs(k, channels, region, core, neutral, camera, cfg, n, rng,
                                 reasons)
    # two pairs that share an edge are two widths of one probe. A grasper's jaw along the
    # probe has straight edges too: with the probe's far side, its outer edge makes a wider
    # cylinder, whose rim beyond the jaw runs over the tissue, and its inner edge (where the
    # jaw lies over the probe) a narrower one, with the probe's dark side beside it where the
    # jaw ends. A highlight down a lit probe has a straight edge too, with the probe beyond it.
    # Such a pair gives way to one whose rims lie on the probe, with less of the dark core
    # beside it, or whose other edge has the tissue beyond it (if every pair gives way to
    # another, in a circle, all are kept).
    kept = [p for p in passed if not any(gives_way(p, other) for other in passed)] or passed
    best_per_region: dict[int, EdgePair] = {}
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
