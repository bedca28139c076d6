"""The marker's features found where a predicted pose puts them (the tracker's quickest path).

From one frame to the next the marker moves a fraction of its feature pitch, and a pose
predicted from the last frames puts every feature within reach of its image. Instead of
detecting blobs and X-junctions anew in a search window (:func:`~radioguide.tracking.detect.
detect_features`), each feature is refined where the pose projects it:

- a chessboard vertex by ``cv2.cornerSubPix`` (the saddle point of the intensity, as the full
  detector refines its ChESS responses), kept if the ring around it has two dark and two bright
  arcs (:func:`~radioguide.tracking.chess.x_junctions`) and it stayed within reach;
- a dot by a darkness-weighted centroid in a window around the prediction, twice (the second
  window tight around the first centroid, about the dot and its rim as the full detector
  weighs them), kept if it is dark against a bright ring of marker background.

The cost is a few array operations on windows of a few pixels, whatever the image size. What
this finds is the input of the pose refinement (:func:`~radioguide.tracking.pose.refine_pose`),
which matches, refines and rejects outliers as it does for detections.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.marker.design import MarkerDesign
from radioguide.tracking.chess import x_junctions
from radioguide.tracking.detect import Detections
from radioguide.tracking.pose import facing_cosines

__all__ = ["MIN_FACING", "features_near"]

MIN_FACING = 0.3  # features seen more obliquely (facing cosine) are left to the full detector
_VERTEX_WINDOW = 2  # cornerSubPix half-window of the full detector (chess_corners, radius 3)
_MIN_CONTRAST = 40.0  # grey levels between a dot and the marker background around it
_MAX_ASYMMETRY = 0.25  # of a vertex's ring: mean |I(a) - I(a + pi)| over its range
_MAX_VERTEX_DARK = 0.5  # a vertex's ring goes below this share of the window's grey range
_MAX_SADDLE_OFF = 0.35  # of a vertex ring's span: its centre from the middle of its extremes
_MIN_RING_BRIGHT = 0.72  # of the ring around a dot (the full detector's min_white)


def _projected(cam: PinholeCamera, design: MarkerDesign, kind: str, rvec: NDArray[np.float64],
               tvec: NDArray[np.float64], margin: float
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Image positions (N, 2) and feature pitch (N,), px, of the features facing the camera."""
    model = design.points(kind)
    facing = facing_cosines(model, rvec, tvec) > MIN_FACING
    R, _ = cv2.Rodrigues(rvec)
    z = (model[facing] @ R.T + tvec)[:, 2]
    if len(z) == 0 or np.any(z <= 0):
        return np.zeros((0, 2)), np.zeros(0)
    proj, _ = cv2.projectPoints(model[facing], rvec, tvec, cam.K, cam.dist)
    px = proj.reshape(-1, 2)
    pitch = cam.K[0, 0] * design.square_mm / z
    inside = ((px[:, 0] >= margin) & (px[:, 0] < cam.width - 1 - margin)
              & (px[:, 1] >= margin) & (px[:, 1] < cam.height - 1 - margin))
    return px[inside], pitch[inside]


def _windows(gray: NDArray[np.float32], centres: NDArray[np.float64], half: int
             ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.float64],
                        NDArray[np.float64]]:
    """Windows of ``2 half + 1`` pixels about the rounded centres.

    Returns:
        (N, P, P) grey levels, (N, 1, P) and (N, P, 1) their pixels' x and y, and (N, P, P)
        squared distances to the (unrounded) centres.
    """
    h, w = gray.shape
    cx = np.clip(np.round(centres[:, 0]).astype(np.intp), half, w - 1 - half)
    cy = np.clip(np.round(centres[:, 1]).astype(np.intp), half, h - 1 - half)
    off = np.arange(-half, half + 1)
    xs, ys = cx[:, None, None] + off[None, None, :], cy[:, None, None] + off[None, :, None]
    r2 = (xs - centres[:, 0, None, None]) ** 2 + (ys - centres[:, 1, None, None]) ** 2
    return gray[ys, xs], xs.astype(np.float64), ys.astype(np.float64), r2


def _weighted_centroids(patch: NDArray[np.float32], xs: NDArray[np.float64],
                        ys: NDArray[np.float64], weight: NDArray[np.float64]
                        ) -> NDArray[np.float64]:
    total = np.maximum(weight.sum(axis=(1, 2)), 1e-9)
    return np.column_stack([(weight * xs).sum(axis=(1, 2)) / total,
                            (weight * ys).sum(axis=(1, 2)) / total])


def _darkness(patch: NDArray[np.float32], lo: NDArray[np.floating], hi: NDArray[np.floating]
              ) -> NDArray[np.float64]:
    """0 at the background level ``hi``, 1 at the darkest ``lo``: (N, P, P)."""
    span = np.maximum(hi - lo, 1.0)[:, None, None]
    return np.clip((hi[:, None, None] - patch) / span, 0.0, 1.0)


def _dark_centroids(gray: NDArray[np.float32], centres: NDArray[np.float64],
                    radius: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 2) darkness-weighted centroids within ``radius`` of each centre."""
    patch, xs, ys, r2 = _windows(gray, centres, int(np.ceil(float(radius.max()))) + 1)
    n = len(centres)
    inside = r2 <= radius[:, None, None] ** 2
    hi = np.percentile(patch.reshape(n, -1), 90, axis=1)
    lo = np.where(inside, patch, np.inf).reshape(n, -1).min(axis=1)
    return _weighted_centroids(patch, xs, ys, _darkness(patch, lo, hi) * inside)


def _grown(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(N, P, P) masks dilated by a 3 x 3 square."""
    rows = mask.copy()
    rows[:, 1:] |= mask[:, :-1]
    rows[:, :-1] |= mask[:, 1:]
    out = rows.copy()
    out[:, :, 1:] |= rows[:, :, :-1]
    out[:, :, :-1] |= rows[:, :, 1:]
    return out


def _connected(mask: NDArray[np.bool_], rows: NDArray[np.intp], cols: NDArray[np.intp],
               steps: int) -> NDArray[np.bool_]:
    """(N, P, P) the part of each mask 8-connected to its seed pixel, within ``steps`` of it."""
    n = len(mask)
    region = np.zeros_like(mask)
    region[np.arange(n), rows, cols] = mask[np.arange(n), rows, cols]
    for _ in range(steps):
        grown = _grown(region) & mask
        if np.array_equal(grown, region):
            break
        region = grown
    return region


def _darkest(smooth: NDArray[np.float32], centres: NDArray[np.float64],
             radius: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 2) the darkest pixel of a smoothed image within ``radius`` of each centre."""
    patch, xs, ys, r2 = _windows(smooth, centres, int(np.ceil(float(radius.max()))))
    n = len(centres)
    k = np.argmin(np.where(r2 <= radius[:, None, None] ** 2, patch, np.inf).reshape(n, -1), axis=1)
    return np.column_stack([xs.reshape(n, -1)[np.arange(n), k % xs.shape[2]],
                            ys.reshape(n, -1)[np.arange(n), k // xs.shape[2]]])


def _segmented_dots(gray: NDArray[np.float32], centres: NDArray[np.float64],
                    reach: NDArray[np.float64], diameter: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Dots segmented and weighted as the full detector does (``detect._isolated_dark``).

    The dot is the pixels darker than half way between its darkest pixel near the centre and
    the background (the 90th percentile of a window 1.5 diameters wide) within ``reach`` of
    the centre and connected to it; it and its one-pixel rim are weighted by darkness for the
    centroid. It is a printed dot if it ends short of ``reach`` and the ring one to two pixels
    outside it is mostly bright (a blob along an edge, a shadow or the marker's rim is not).

    Returns:
        (N, 2) centroids, (N,) contrast (background minus darkest, grey levels) and (N,)
        which are isolated dark dots.
    """
    half = int(np.ceil(max(float(reach.max()), 1.5 * float(diameter.max())))) + 3
    patch, xs, ys, r2 = _windows(gray, centres, half)
    n = len(centres)
    hi = np.percentile(patch.reshape(n, -1), 90, axis=1)
    centre = np.argmin(r2.reshape(n, -1), axis=1)  # the pixel nearest the centre
    rows, cols = np.divmod(centre, patch.shape[2])
    lo = np.min([patch[np.arange(n), np.clip(rows + dy, 0, patch.shape[1] - 1),
                       np.clip(cols + dx, 0, patch.shape[2] - 1)]
                 for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    near = r2 <= reach[:, None, None] ** 2
    mid = 0.5 * (lo + hi)[:, None, None]
    dark = _connected(near & (patch < mid), rows, cols, int(np.ceil(float(reach.max()))) + 1)
    rim = _grown(dark)
    ring = _grown(rim) & ~rim
    bright = ((patch > mid) & ring).sum(axis=(1, 2)) / np.maximum(ring.sum(axis=(1, 2)), 1)
    ends = ~(dark & (r2 > (reach[:, None, None] - 1.0) ** 2)).any(axis=(1, 2))
    centroids = _weighted_centroids(patch, xs, ys, _darkness(patch, lo, hi) * rim)
    return centroids, hi - lo, ends & (bright >= _MIN_RING_BRIGHT)


def _dots(gray: NDArray[np.float32], pred: NDArray[np.float64], pitch: NDArray[np.float64],
          diameter: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Dots refined about their predicted images: (N, 2) centroids and (N,) diameters, px."""
    if len(pred) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    # the darkest spot of the image smoothed to the dot's size, within reach of the prediction
    sigma = max(1.0, 0.25 * float(np.median(diameter)))
    start = _darkest(cv2.GaussianBlur(gray, (0, 0), sigma), pred, 0.45 * pitch)
    centre = _dark_centroids(gray, start, 0.5 * diameter + 1.0)  # the dot and a 1 px rim
    # the dot as the full detector segments it: within reach, short of the next dot
    reach = np.minimum(0.75 * diameter + 2.0, pitch - 0.5 * diameter - 1.0)
    centre, contrast, isolated = _segmented_dots(gray, centre, reach, diameter)
    moved = np.linalg.norm(centre - pred, axis=1)
    ok = isolated & (contrast >= _MIN_CONTRAST) & (moved <= 0.45 * pitch)
    return centre[ok], diameter[ok]


def _vertices(gray: NDArray[np.float32], smooth: NDArray[np.float32], pred: NDArray[np.float64],
              pitch: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vertices refined about their predicted images (saddle points that are X-junctions).

    ``smooth`` is ``gray`` smoothed as the full detector smooths it for the same test.
    """
    if len(pred) == 0:
        return np.zeros((0, 2))
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    refined = pred.astype(np.float32).reshape(-1, 1, 2)
    # a window wide enough to reach the vertex, then the full detector's (a 5 x 5 window)
    for win in (int(np.clip(round(0.3 * float(np.median(pitch))), 2, 10)), _VERTEX_WINDOW):
        refined = cv2.cornerSubPix(gray, refined, (win, win), (-1, -1), crit)
    pts = np.asarray(refined, dtype=np.float64).reshape(-1, 2)
    radius = float(np.clip(0.3 * np.median(pitch), 2.0, 8.0))
    ok = x_junctions(smooth, pts[:, 0], pts[:, 1], radius) & _point_symmetric(smooth, pts, radius)
    ok &= np.linalg.norm(pts - pred, axis=1) <= 0.4 * pitch
    return pts[ok]


def _point_symmetric(img: NDArray[np.float32], pts: NDArray[np.float64], radius: float
                     ) -> NDArray[np.bool_]:
    """Whether the ring about each point looks the same half a turn on, as at a vertex.

    Opposite squares of a vertex have one colour (the ChESS diff response is small there);
    at the corner of one square, an edge or a dot beside a square they differ.
    """
    ang = 2.0 * np.pi * np.arange(32) / 32.0
    px = (pts[:, 0, None] + radius * np.cos(ang)[None]).astype(np.float32)
    py = (pts[:, 1, None] + radius * np.sin(ang)[None]).astype(np.float32)
    ring = cv2.remap(img, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    span = ring.max(axis=1) - ring.min(axis=1)
    diff = np.abs(ring[:, :16] - ring[:, 16:]).mean(axis=1)
    # black squares on white paper: the ring reaches the window's dark half and its bright
    # end (not the dark end: squares lit from the side are grey beside black dots), and the
    # point is a saddle, midway between the ring's extremes (a highlight along a shiny
    # instrument is point-symmetric too, but bright where it is crossed)
    lo, hi = np.percentile(img, [5, 95])
    dark = ring.min(axis=1) <= lo + _MAX_VERTEX_DARK * (hi - lo)
    bright = ring.max(axis=1) >= lo + 0.65 * (hi - lo)
    centre = cv2.remap(img, pts[:, :1].astype(np.float32), pts[:, 1:].astype(np.float32),
                       cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[:, 0]
    middle = 0.5 * (ring.max(axis=1) + ring.min(axis=1))
    saddle = np.abs(centre - middle) <= _MAX_SADDLE_OFF * span
    return (diff <= _MAX_ASYMMETRY * np.maximum(span, 1.0)) & dark & bright & saddle


def features_near(gray: NDArray[np.uint8], cam: PinholeCamera, design: MarkerDesign,
                  rvec: NDArray[np.float64], tvec: NDArray[np.float64], use_dots: bool = True,
                  use_vertices: bool = True) -> Detections:
    """The marker's dots and vertices found about where a pose projects them.

    Args:
        gray: (H, W) uint8 grey image.
        cam: Its camera.
        design: The marker.
        rvec: (3,) Rodrigues vector of the predicted ``T_cam_probe``.
        tvec: (3,) its translation, mm.
        use_dots: Look for the dots.
        use_vertices: Look for the vertices.

    Returns:
        The features found (no stripe pixels), in image pixels: dots as the centroids of their
        images, vertices at their saddle points.
    """
    rvec = np.asarray(rvec, dtype=np.float64).reshape(3)
    tvec = np.asarray(tvec, dtype=np.float64).reshape(3)
    dot_px, dot_pitch = (_projected(cam, design, "dot", rvec, tvec, 2.0) if use_dots
                         else (np.zeros((0, 2)), np.zeros(0)))
    vertex_px, vertex_pitch = (_projected(cam, design, "vertex", rvec, tvec, 3.0) if use_vertices
                               else (np.zeros((0, 2)), np.zeros(0)))
    pitch = np.concatenate([dot_pitch, vertex_pitch])
    empty = Detections(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)))
    if len(pitch) == 0:
        return empty
    # only the marker's neighbourhood is looked at: the cost does not grow with the image
    pts = np.vstack([dot_px, vertex_px])
    margin = 2.0 * float(pitch.max()) + 8.0
    x0, y0 = (int(max(0.0, v)) for v in pts.min(0) - margin)
    x1 = int(min(gray.shape[1], pts[:, 0].max() + margin + 1))
    y1 = int(min(gray.shape[0], pts[:, 1].max() + margin + 1))
    img = gray[y0:y1, x0:x1].astype(np.float32)
    off = np.array([x0, y0], dtype=np.float64)
    diameter = dot_pitch * design.dot_diameter_mm / design.square_mm
    dots, sizes = _dots(img, dot_px - off, dot_pitch, diameter)
    vertices = _vertices(img, cv2.GaussianBlur(img, (0, 0), 0.8), vertex_px - off, vertex_pitch)
    if len(dots) and len(vertices):
        # midway between two dots of a line, a bright gap between dark dots looks like a
        # vertex (as for the full detector, detect._between_dots)
        gap = np.linalg.norm(vertices[:, None] - dots[None], axis=2)
        vertices = vertices[np.sum(gap < 0.75 * float(np.median(dot_pitch)), axis=1) < 2]
    return Detections(dots=dots + off, dot_sizes=sizes, vertices=vertices + off,
                      green=np.zeros((0, 2)))
