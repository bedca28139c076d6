"""Feature detection for the dual-pattern marker: dots, chessboard vertices, the green stripe.

Dots come from ``cv2.SimpleBlobDetector`` (dark, round, convex), vertices from the ChESS
detector (:mod:`radioguide.tracking.chess`). Both are searched only near the marker's white
background (bright, unsaturated pixels), and a dot that sits on a vertex's checker squares is
dropped: the black squares meeting at a vertex look like blobs (thesis ch. 3). The green stripe
is segmented in HSV, which separates colour from intensity.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.tracking.chess import chess_corners
from radioguide.tracking.lines import axis_direction

__all__ = ["Detections", "DetectorParams", "detect_features", "green_mask", "marker_boxes"]


@dataclass(frozen=True)
class DetectorParams:
    """Detector settings (pixel units).

    Attributes:
        chess_radii: ChESS ring radii (small ones for small squares, large ones for large).
        min_dot_area: Smallest dot area.
        max_dot_area: Largest dot area.
        white_min_value: Marker background: minimum HSV value (0-255).
        white_max_saturation: Marker background: maximum HSV saturation (0-255).
        green_hue: Hue range of the stripe (OpenCV hue, 0-180).
        green_min_saturation: Minimum saturation of the stripe.
        green_min_chroma: Minimum excess of green over red and blue (0-255).
        min_marker_area: Smallest white region (px) taken as part of the marker.
        use_dots: Detect the circular dots (False: vertices only, for the validation study).
        use_vertices: Detect the chessboard vertices (False: dots only).
        wide_chess_radii: Ring radii of a second search, made only when the first gives no
            confirmed pose: a blur circle wider than the small ring (defocus, the printer's
            blur, a streak) leaves it inside one grey smear, while a wider ring still sees the
            vertex's four sectors. Empty: no second search.
    """

    chess_radii: tuple[float, ...] = (3.0,)
    min_dot_area: float = 5.0
    max_dot_area: float = 4000.0
    white_min_value: int = 110
    white_max_saturation: int = 70
    green_hue: tuple[int, int] = (40, 90)
    green_min_saturation: int = 80
    green_min_chroma: int = 30
    min_marker_area: float = 40.0
    use_dots: bool = True
    use_vertices: bool = True
    wide_chess_radii: tuple[float, ...] = (6.0,)


@dataclass
class Detections:
    """Features found in one image (full-image pixel coordinates).

    Attributes:
        dots: (N, 2) dot centres.
        dot_sizes: (N,) dot diameters, px.
        vertices: (M, 2) vertex positions.
        green: (K, 2) pixels of the green stripe.
        enclosed_dots: (L, 2) every dark spot enclosed by marker white, ``dots`` among them,
            before the test that drops those beside a vertex (checker squares): under a streak
            or defocus, neighbouring dots of an end face's ring raise ChESS vertices between
            them in any direction, and the test would drop the ring (None: ``dots``).
        enclosed_dot_sizes: (L,) their diameters, px.
    """

    dots: NDArray[np.float64]
    dot_sizes: NDArray[np.float64]
    vertices: NDArray[np.float64]
    green: NDArray[np.float64]
    enclosed_dots: NDArray[np.float64] | None = None
    enclosed_dot_sizes: NDArray[np.float64] | None = None

    def ring_pool(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The dots to search for end-face rings in, and their sizes (``enclosed_dots``)."""
        if self.enclosed_dots is None or self.enclosed_dot_sizes is None:
            return self.dots, self.dot_sizes
        return self.enclosed_dots, self.enclosed_dot_sizes


def _green_pixels(hsv: NDArray[np.uint8], rgb: NDArray[np.int16], p: DetectorParams
                  ) -> NDArray[np.float64]:
    """(K, 2) pixels of the green stripe."""
    mask = ((hsv[..., 0] >= p.green_hue[0]) & (hsv[..., 0] <= p.green_hue[1])
            & (hsv[..., 1] >= p.green_min_saturation) & (hsv[..., 2] >= 60)
            # dark noisy pixels have random hue and high saturation: demand real chroma
            & (rgb[..., 1] - np.maximum(rgb[..., 0], rgb[..., 2]) >= p.green_min_chroma))
    ys, xs = np.nonzero(mask)
    return np.column_stack([xs, ys]).astype(np.float64)


def green_mask(rgb: NDArray[np.uint8], box: tuple[int, int, int, int],
               params: DetectorParams | None = None) -> NDArray[np.bool_]:
    """The green stripe's pixels within a box of the image.

    Args:
        rgb: (H, W, 3) uint8 RGB image.
        box: ``(x0, y0, x1, y1)`` the pixels classified (clipped to the image).
        params: Detector settings.

    Returns:
        (H, W) mask, True on the stripe's pixels in the box.
    """
    p = params or DetectorParams()
    h, w = rgb.shape[:2]
    x0, y0 = max(0, int(box[0])), max(0, int(box[1]))
    x1, y1 = min(w, int(box[2])), min(h, int(box[3]))
    mask = np.zeros((h, w), bool)
    if x1 > x0 and y1 > y0:
        crop = np.ascontiguousarray(rgb[y0:y1, x0:x1])
        g = _green_pixels(cv2.cvtColor(crop, cv2.COLOR_RGB2HSV), crop.astype(np.int16),
                          p).astype(np.intp)
        mask[g[:, 1] + y0, g[:, 0] + x0] = True
    return mask


def _blob_detector(p: DetectorParams) -> cv2.SimpleBlobDetector:
    bp = cv2.SimpleBlobDetector_Params()
    bp.filterByColor = True
    bp.blobColor = 0
    bp.minThreshold, bp.maxThreshold, bp.thresholdStep = 30, 220, 15
    bp.minRepeatability = 2
    bp.minDistBetweenBlobs = 2.0
    bp.filterByArea = True
    bp.minArea, bp.maxArea = p.min_dot_area, p.max_dot_area
    bp.filterByCircularity = True
    bp.minCircularity = 0.5
    bp.filterByInertia = True
    bp.minInertiaRatio = 0.05  # dots near the limb are thin ellipses
    bp.filterByConvexity = True
    bp.minConvexity = 0.85
    return cv2.SimpleBlobDetector_create(bp)


def _isolated_dark(gray: NDArray[np.uint8], white: NDArray[np.bool_], pts: NDArray[np.float64],
                   sizes: NDArray[np.float64], min_white: float = 0.72
                   ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Which blobs are dark spots enclosed by marker background (the printed dots), and where.

    The blob is segmented around its centre (half way between its darkest pixel and the local
    background); a ring one to two pixels outside it must be mostly marker white (a wider one
    reaches the next dot of a line seen nearly end-on, whose axial pitch shrinks to ~5 px at
    100 mm: with a 7 x 7 ring instead of 5 x 5 the yaw sweep at 100 mm lost the probe from 22
    instead of 18 degrees from end-on), and the blob must end within its window. Blobs along an
    edge (a grasper's silhouette, the marker's rim) run out of the window or have tissue and
    shadow around them; checker squares touch their diagonal neighbours.

    The centre returned is the darkness-weighted centroid of the segmented dot and its one-pixel
    rim (the area centroid to a fraction of a pixel): the blob detector's own centre, an average
    over binarisations, strays by pixels on large dots.

    Returns:
        (N,) which blobs are kept and (N, 2) their centres (input centres where not kept).
    """
    h, w = gray.shape
    keep = np.zeros(len(pts), bool)
    centres = pts.copy()
    inner, outer = np.ones((3, 3), np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    for i, ((x, y), d) in enumerate(zip(pts, sizes, strict=True)):
        m = int(np.ceil(1.5 * d)) + 4
        xi, yi = int(round(x)), int(round(y))
        xa, xb, ya, yb = max(0, xi - m), min(w, xi + m + 1), max(0, yi - m), min(h, yi + m + 1)
        patch = gray[ya:yb, xa:xb]
        cy, cx = yi - ya, xi - xa
        if not (0 <= cy < patch.shape[0] and 0 <= cx < patch.shape[1]):
            continue
        lo = float(patch[max(0, cy - 1):cy + 2, max(0, cx - 1):cx + 2].min())
        flat = patch.ravel()
        k90 = (9 * (flat.size - 1)) // 10
        hi = float(np.partition(flat, k90)[k90])
        dark = (patch < 0.5 * (lo + hi)).astype(np.uint8)
        if not dark[cy, cx]:
            continue
        _, labels = cv2.connectedComponents(dark, connectivity=8)
        blob = (labels == labels[cy, cx]).astype(np.uint8)
        ys, xs = np.nonzero(blob)
        if min(ys.min(), xs.min()) == 0 or ys.max() == patch.shape[0] - 1 \
                or xs.max() == patch.shape[1] - 1:
            continue
        rim = cv2.dilate(blob, inner) > 0
        ring = (cv2.dilate(blob, outer) > 0) & ~rim
        keep[i] = bool(white[ya:yb, xa:xb][ring].mean() >= min_white)
        if keep[i]:
            ry, rx = np.nonzero(rim)
            weight = np.clip((hi - patch[ry, rx]) / max(hi - lo, 1.0), 0.0, 1.0)
            if weight.sum() > 0:
                centres[i] = [xa + weight @ rx / weight.sum(), ya + weight @ ry / weight.sum()]
    return keep, centres


def _between_dots(vertices: NDArray[np.float64], dots: NDArray[np.float64],
                  sizes: NDArray[np.float64], ring_radius: float, max_angle_deg: float = 25.0
                  ) -> NDArray[np.bool_]:
    """Which vertices sit midway between two neighbouring dots of a line.

    Two dark dots across a bright gap answer the ChESS test like an X-junction once the ring
    reaches both (dots less than about five ring radii apart), and at long range the gap blurs
    to mid-grey. Two checker squares meeting at a true vertex have it midway too, but they lie
    diagonally to the marker's lines, while neighbouring dots lie along them (the axis
    direction, from nearest-neighbour links).
    """
    out = np.zeros(len(vertices), bool)
    axis = axis_direction([dots, vertices])
    if axis is None or len(dots) < 2 or len(vertices) == 0:
        return out
    i, j = np.triu_indices(len(dots), 1)
    sep = dots[j] - dots[i]
    length = np.linalg.norm(sep, axis=1)
    along = np.abs(sep @ axis) >= np.cos(np.deg2rad(max_angle_deg)) * length
    pair = along & (length <= np.minimum(2.5 * np.maximum(sizes[i], sizes[j]), 5.0 * ring_radius))
    mids, half = 0.5 * (dots[i] + dots[j])[pair], 0.25 * length[pair]
    if len(mids):
        d = np.linalg.norm(vertices[:, None] - mids[None], axis=2)
        out = np.any(d < half[None], axis=1)
    return out


def _vertices(gray: NDArray[np.uint8], radii: tuple[float, ...]) -> NDArray[np.float64]:
    """ChESS vertices at several ring radii, merged (detections within 2 px are one)."""
    found = np.zeros((0, 2))
    for r in radii:
        pts = np.asarray(chess_corners(gray, radius=r)[0], dtype=np.float64).reshape(-1, 2)
        if len(found) and len(pts):
            pts = pts[np.linalg.norm(pts[:, None] - found[None], axis=2).min(1) > 2.0]
        # in the detector's order, a point within 2 px of an earlier kept one is dropped
        close = np.triu(np.linalg.norm(pts[:, None] - pts[None], axis=2) <= 2.0, 1)
        keep = np.ones(len(pts), bool)
        for i, j in zip(*np.nonzero(close), strict=True):  # row-major: i's fate is settled
            if keep[i]:
                keep[j] = False
        found = np.vstack([found, pts[keep]])
    return found


def _marker_regions(hsv: NDArray[np.uint8], p: DetectorParams
                    ) -> tuple[NDArray[np.bool_], list[NDArray[np.int32]]]:
    """The marker's white background and the outer contours of its regions.

    White is bright and unsaturated; a region has at least ``p.min_marker_area`` px, and its
    holes (the dots and squares) belong to it.
    """
    white = (hsv[..., 2] >= p.white_min_value) & (hsv[..., 1] <= p.white_max_saturation)
    white_u8 = cv2.morphologyEx(white.astype(np.uint8), cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    contours, _ = cv2.findContours(white_u8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    return white, [c for c in contours if cv2.contourArea(c) >= p.min_marker_area]


def marker_boxes(rgb: NDArray[np.uint8], params: DetectorParams | None = None
                 ) -> tuple[tuple[int, int, int, int], tuple[int, int, int, int]] | None:
    """The box of the marker-white region with the most printed pattern, and of its pattern.

    The pattern is a region's holes (its dots and squares, at least 20 px). A far marker is
    smaller than the grasper's shaft beside it, which is as white: hence the most holes, not
    the largest region. The region can take in the grasper or the cable beside the strip,
    whose long straight edges would dominate any analysis of its box: hence the pattern's own
    box.

    Args:
        rgb: (H, W, 3) uint8 RGB image.
        params: Detector settings (the white thresholds, the least area).

    Returns:
        ``(region, pattern)``, each ``(x0, y0, x1, y1)``, px, exclusive ends; None when no
        white region has a pattern.
    """
    white, contours = _marker_regions(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV),
                                      params or DetectorParams())
    best: tuple[int, tuple[int, int, int, int], tuple[int, int, int, int]] | None = None
    for contour in contours:
        x, y, w, h = cv2.boundingRect(contour)
        filled = np.zeros((h, w), np.uint8)
        cv2.drawContours(filled, [contour], -1, 1, thickness=cv2.FILLED, offset=(-x, -y))
        holes = (cv2.erode(filled, np.ones((3, 3), np.uint8)).astype(bool)
                 & ~white[y:y + h, x:x + w])
        ys, xs = np.nonzero(holes)
        if len(xs) >= 20 and (best is None or len(xs) > best[0]):
            best = (len(xs), (x, y, x + w, y + h),
                    (x + int(xs.min()), y + int(ys.min()), x + int(xs.max()) + 1,
                     y + int(ys.max()) + 1))
    return None if best is None else (best[1], best[2])


def detect_features(rgb: NDArray[np.uint8], roi: tuple[int, int, int, int] | None = None,
                    params: DetectorParams | None = None) -> Detections:
    """Detect dots, vertices and the green stripe.

    Args:
        rgb: (H, W, 3) uint8 RGB image.
        roi: Optional ``(x0, y0, x1, y1)`` search window (the tracker's fast path).
        params: Detector settings.

    Returns:
        The detections, in full-image coordinates.
    """
    p = params or DetectorParams()
    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, w, h)
    x0, y0 = max(0, int(x0)), max(0, int(y0))
    x1, y1 = min(w, int(x1)), min(h, int(y1))
    empty = Detections(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)))
    if x1 - x0 < 8 or y1 - y0 < 8:
        return empty
    crop = np.ascontiguousarray(rgb[y0:y1, x0:x1])
    hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)
    white, contours = _marker_regions(hsv, p)
    if not contours:
        return empty
    filled = np.zeros(white.shape, np.uint8)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    near = cv2.dilate(filled, np.ones((7, 7), np.uint8)) > 0
    # the green stripe borders the white region: look for it in a generous box around it
    bx, by, bw, bh = cv2.boundingRect(np.vstack(contours))
    gpad = int(0.4 * max(bw, bh)) + 8
    gx0, gy0 = max(0, bx - gpad), max(0, by - gpad)
    ghsv = hsv[gy0:by + bh + gpad, gx0:bx + bw + gpad]
    grgb = crop[gy0:by + bh + gpad, gx0:bx + bw + gpad].astype(np.int16)
    green_pts = _green_pixels(ghsv, grgb, p) + [gx0 + x0, gy0 + y0]
    # search only the marker's bounding box from here on
    pad = 8
    cx0, cy0 = max(0, bx - pad), max(0, by - pad)
    cx1, cy1 = min(crop.shape[1], bx + bw + pad), min(crop.shape[0], by + bh + pad)
    x0, y0 = x0 + cx0, y0 + cy0
    crop, near = crop[cy0:cy1, cx0:cx1], near[cy0:cy1, cx0:cx1]
    gray = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY)
    # vertices
    vpts = _vertices(gray, p.chess_radii) if p.use_vertices else np.zeros((0, 2))
    if len(vpts):
        iv = np.clip(np.round(vpts).astype(int), 0, [gray.shape[1] - 1, gray.shape[0] - 1])
        vpts = vpts[near[iv[:, 1], iv[:, 0]]]
    # dots
    keypoints = (_blob_detector(p).detect(gray, mask=near.astype(np.uint8) * 255)
                 if p.use_dots else [])
    dots = np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2)
    sizes = np.array([k.size for k in keypoints], dtype=np.float64)
    if len(dots):
        ok, dots = _isolated_dark(gray, white[cy0:cy1, cx0:cx1], dots, sizes)
        dots, sizes = dots[ok], sizes[ok]
    enclosed, enclosed_sizes = dots, sizes
    if len(dots):
        # checker squares look like blobs: find the vertices for this test even when they are
        # not used for the pose
        vtest = vpts if p.use_vertices else _vertices(gray, p.chess_radii)
        vtest = vtest[~_between_dots(vtest, dots, sizes, max(p.chess_radii))]
        if p.use_vertices:
            vpts = vtest
        if len(vtest):
            d = np.linalg.norm(dots[:, None] - vtest[None], axis=2).min(1)
            keep = d > 1.6 * sizes  # a checker square's centre is ~0.7 square from its vertex
            dots, sizes = dots[keep], sizes[keep]
    off = np.array([x0, y0], dtype=np.float64)
    return Detections(dots=dots + off, dot_sizes=sizes, vertices=vpts + off,
                      green=green_pts, enclosed_dots=enclosed + off,
                      enclosed_dot_sizes=enclosed_sizes)
