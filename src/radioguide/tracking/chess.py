"""The ChESS corner detector for chessboard vertices (X-junctions).

Written from the paper: S. Bennett and J. Lasenby, "ChESS - Quick and robust detection of
chess-board features", Computer Vision and Image Understanding 118, 2014. Sixteen samples
``I_0 .. I_15`` on a ring around each pixel give

- the sum response ``SR = sum_{n=0..3} |(I_n + I_{n+8}) - (I_{n+4} + I_{n+12})|``, large where
  opposite quadrants agree and neighbouring quadrants differ (an X-junction);
- the diff response ``DR = sum_{n=0..7} |I_n - I_{n+8}|``, large on edges and stripes;
- the mean response ``MR = |mean(ring) - mean(centre and its 4 neighbours)|``, large on blobs;

and the response ``R = SR - DR - 16 MR``. The image is smoothed with a Gaussian first (as in
thesis ch. 3), responses are kept at local maxima (the non-maximum suppression criterion of
A. Neubeck and L. Van Gool, "Efficient non-maximum suppression", ICPR 2006, evaluated with a
max filter) above a threshold, and refined to sub-pixel with ``cv2.cornerSubPix``.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["chess_corners", "chess_response", "x_junctions"]


def _ring_offsets(radius: float) -> list[tuple[int, int]]:
    """Sixteen (dy, dx) offsets on a circle, counter-clockwise from +x."""
    ang = 2.0 * np.pi * np.arange(16) / 16.0
    return [(round(radius * np.sin(a)), round(radius * np.cos(a))) for a in ang]


def chess_response(gray: NDArray, radius: float = 5.0, blur_sigma: float = 0.8) -> NDArray:
    """ChESS response of every pixel.

    Args:
        gray: (H, W) grayscale image (any numeric type).
        radius: Ring radius in pixels (5 in the paper; keep it below the square size).
        blur_sigma: Standard deviation of the Gaussian pre-filter, pixels (0 = none).

    Returns:
        (H, W) float32 response; 0 within ``radius + 1`` px of the border.
    """
    img = np.asarray(gray, dtype=np.float32)
    if blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
    h, w = img.shape
    m = int(np.ceil(radius)) + 1
    out = np.zeros((h, w), np.float32)
    if h <= 2 * m or w <= 2 * m:
        return out

    def at(dy: int, dx: int) -> NDArray:
        return img[m + dy: h - m + dy, m + dx: w - m + dx]

    ring = [at(dy, dx) for dy, dx in _ring_offsets(radius)]
    sr = sum(np.abs((ring[n] + ring[n + 8]) - (ring[n + 4] + ring[n + 12])) for n in range(4))
    dr = sum(np.abs(ring[n] - ring[n + 8]) for n in range(8))
    ring_mean = sum(ring) / 16.0
    local = (at(0, 0) + at(-1, 0) + at(1, 0) + at(0, -1) + at(0, 1)) / 5.0
    out[m: h - m, m: w - m] = sr - dr - 16.0 * np.abs(ring_mean - local)
    return out


def x_junctions(img: NDArray[np.float32], xs: NDArray, ys: NDArray, radius: float
                 ) -> NDArray[np.bool_]:
    """Check the ring around candidates: exactly two dark and two bright arcs.

    A vertex seen square-on has four sectors of a quarter turn each; seen obliquely the
    checker is sheared and the dark arcs shrink to about a sixth of the ring each, which is
    the least accepted. (The ChESS response is also high between two dark dots across a bright
    gap; the tracker's detector drops such responses by their position between the dots.)
    """
    if len(xs) == 0:
        return np.zeros(0, bool)
    ang = 2.0 * np.pi * np.arange(32) / 32.0
    px = (xs[:, None] + radius * np.cos(ang)[None]).astype(np.float32)
    py = (ys[:, None] + radius * np.sin(ang)[None]).astype(np.float32)
    ring = cv2.remap(img, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    mid = 0.5 * (ring.min(1, keepdims=True) + ring.max(1, keepdims=True))
    dark = ring < mid
    changes = np.count_nonzero(dark != np.roll(dark, 1, axis=1), axis=1)
    frac = dark.mean(1)
    return (changes == 4) & (frac >= 0.15) & (frac <= 0.85)


def chess_corners(gray: NDArray, radius: float = 5.0, threshold: float | None = None,
                  nms_radius: int = 3, blur_sigma: float = 0.8, subpix: bool = True
                  ) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
    """Detect chessboard vertices.

    Args:
        gray: (H, W) grayscale image, 8-bit or float in [0, 255].
        radius: ChESS ring radius, px.
        threshold: Minimum response; default a quarter of the largest response, at least 20
            grey levels of contrast.
        nms_radius: Half-size of the non-maximum suppression window, px.
        blur_sigma: Gaussian pre-filter, px.
        subpix: Refine positions with ``cv2.cornerSubPix``.

    Returns:
        ``(points, responses)``: (N, 2) positions ``(x, y)`` and their (N,) responses, strongest
        first.
    """
    resp = chess_response(gray, radius, blur_sigma)
    peak = float(resp.max()) if resp.size else 0.0
    thr = max(0.25 * peak, 20.0 * 4) if threshold is None else threshold
    if peak <= thr:
        return np.zeros((0, 2)), np.zeros(0, np.float32)
    k = 2 * nms_radius + 1
    local_max = cv2.dilate(resp, np.ones((k, k), np.uint8))
    ys, xs = np.nonzero((resp >= local_max) & (resp > thr))
    img = np.asarray(gray, dtype=np.float32)
    smooth = cv2.GaussianBlur(img, (0, 0), blur_sigma) if blur_sigma > 0 else img
    ok = x_junctions(smooth, xs, ys, radius)
    ys, xs = ys[ok], xs[ok]
    vals = resp[ys, xs]
    order = np.argsort(-vals)
    pts = np.column_stack([xs[order], ys[order]]).astype(np.float32)
    if subpix and len(pts):
        win = max(2, int(round(radius * 0.8)))
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
        g = np.asarray(gray, dtype=np.float32)
        pts = cv2.cornerSubPix(g, pts.reshape(-1, 1, 2), (win, win), (-1, -1), crit).reshape(-1, 2)
    return pts.astype(np.float64), vals[order]
