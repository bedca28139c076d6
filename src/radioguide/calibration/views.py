"""Which calibration views to use: the board found, sharp, enough of it, not a repeat.

A calibration is only as good as its views. Each image's board detection is screened:

- *not found*: no board (a chessboard must be in full view);
- *partial*: a ChArUco board with fewer than ``min_fraction`` of its corners;
- *blurred*: the edges between squares wider than ``max_blur_px`` (the Gaussian sigma of a
  step edge, measured on profiles across the board's own edges: a step blurred by sigma has a
  largest slope of contrast / (sigma sqrt(2 pi)));
- *near-duplicate*: the same corners within ``duplicate_px`` (median) of a view kept before: a
  board held still for a second gives 25 copies of one view, which weight it 25 times.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.calibration.board import CalibrationBoard, Detection

__all__ = ["ScreenSettings", "ScreenedView", "edge_blur_px", "mark_duplicates", "screen_views"]

_SAMPLES = 33  # samples along an edge profile

@dataclass(frozen=True)
class ScreenSettings:
    """Thresholds of :func:`screen_views`.

    Attributes:
        max_blur_px: Largest edge blur (Gaussian sigma), px.
        min_fraction: Smallest share of the board's corners a ChArUco view must show.
        duplicate_px: Views whose shared corners lie within this (median) of a kept view's, px.
    """

    max_blur_px: float = 1.5
    min_fraction: float = 0.5
    duplicate_px: float = 8.0


@dataclass
class ScreenedView:
    """One image's verdict.

    Attributes:
        name: The image's name (file stem or frame number).
        detection: The board's corners (None when not found).
        blur_px: Edge blur (Gaussian sigma), px; NaN when not measured.
        rejected: Why the view is not used ("" when it is).
        error_px: RMS reprojection error after calibration, px (NaN before, or unused).
    """

    name: str
    detection: Detection | None
    blur_px: float = float("nan")
    rejected: str = ""
    error_px: float = float("nan")

    @property
    def used(self) -> bool:
        """Whether the view goes into the calibration."""
        return not self.rejected


def edge_blur_px(gray: NDArray[np.uint8], board: CalibrationBoard,
                 detection: Detection) -> float:
    """The blur of the board's edges, as the sigma of a Gaussian, px.

    Profiles cross each edge between two neighbouring corners at its midpoint, along the
    direction to the next row (or column) of corners, reaching 0.4 of a square into the black
    square and 0.4 (chessboard) or 0.12 (ChArUco: its markers start 0.15 in) into the white one.

    Args:
        gray: (H, W) uint8 image.
        board: The board.
        detection: Its corners in ``gray``.

    Returns:
        The median over the edges (NaN with no measurable edge).
    """
    ids = detection.ids
    pos = board.grid_position(ids)
    lookup = {(int(c), int(r)): i for i, (c, r) in enumerate(pos)}
    white_reach = 0.12 if board.kind == "charuco" else 0.4
    samples, spans = [], []
    for i, (c, r) in enumerate(pos):
        for along, across in (((1, 0), (0, 1)), ((0, 1), (1, 0))):
            j = lookup.get((int(c) + along[0], int(r) + along[1]))
            k = lookup.get((int(c) + across[0], int(r) + across[1]))
            if j is None or k is None:
                continue
            p, q, n = (detection.corners_px[x] for x in (i, j, k))
            mid, step = 0.5 * (p + q), n - p
            # corner (c, r) is the top left of square (c + 1, r + 1), the one on the +across
            # side of both its edges; a square is black where its indices sum even
            plus_black = (c + r) % 2 == 0
            lo, hi = (white_reach, 0.4) if plus_black else (0.4, white_reach)
            t = np.linspace(-lo, hi, _SAMPLES)
            samples.append(mid + t[:, None] * step)
            spans.append(np.linalg.norm(step) * (lo + hi) / (_SAMPLES - 1))
    if not samples:
        return float("nan")
    pts = np.asarray(samples, dtype=np.float32)
    prof = cv2.remap(gray.astype(np.float32), pts[..., 0], pts[..., 1], cv2.INTER_LINEAR)
    contrast = np.abs(prof[:, -3:].mean(axis=1) - prof[:, :3].mean(axis=1))
    slope = np.abs(np.diff(prof, axis=1)).max(axis=1) / np.asarray(spans)
    ok = (contrast > 20) & (slope > 0)
    if not np.any(ok):
        return float("nan")
    return float(np.median(contrast[ok] / (slope[ok] * np.sqrt(2 * np.pi))))


def screen_views(board: CalibrationBoard, images: Iterable[tuple[str, NDArray[np.uint8]]],
                 settings: ScreenSettings | None = None, repeats: bool = True
                 ) -> list[ScreenedView]:
    """Detect the board in every image and screen the views (see the module docstring).

    Args:
        board: The board.
        images: ``(name, gray)`` pairs, gray (H, W) uint8.
        settings: Thresholds.
        repeats: Reject near-duplicates too (a stereo pair's are judged on both cameras:
            :func:`mark_duplicates` with ``partners``).

    Returns:
        One :class:`ScreenedView` per image, in order.
    """
    settings = settings or ScreenSettings()
    views = []
    for name, gray in images:
        det = board.detect(gray)
        view = ScreenedView(name, det)
        if det is None:
            view.rejected = "board not found"
        elif len(det.ids) < settings.min_fraction * board.n_corners:
            view.rejected = f"partial ({len(det.ids)} of {board.n_corners} corners)"
        else:
            view.blur_px = edge_blur_px(gray, board, det)
            if not view.blur_px <= settings.max_blur_px:
                view.rejected = f"blurred (edges {view.blur_px:.1f} px)"
        views.append(view)
    if repeats:
        mark_duplicates(views, settings.duplicate_px)
    return views


def mark_duplicates(views: list[ScreenedView], duplicate_px: float,
                    partners: list[ScreenedView] | None = None) -> None:
    """Reject each used view whose corners repeat an earlier used view's.

    Args:
        views: The views, in order; changed in place.
        duplicate_px: Median distance of shared corners below which a view repeats another.
        partners: Stereo: the other camera's views (the same length); a pair repeats another
            only where both cameras' views do, and both are rejected together.
    """
    kept: list[int] = []
    for i, view in enumerate(views):
        if not view.used or (partners is not None and not partners[i].used):
            continue
        twin = next((j for j in kept if _same(views[j], view, duplicate_px)
                     and (partners is None or _same(partners[j], partners[i], duplicate_px))),
                    None)
        if twin is None:
            kept.append(i)
            continue
        view.rejected = f"near-duplicate of {views[twin].name}"
        if partners is not None:
            partners[i].rejected = view.rejected


def _same(a: ScreenedView, b: ScreenedView, duplicate_px: float) -> bool:
    assert a.detection is not None and b.detection is not None
    shared, ia, ib = np.intersect1d(a.detection.ids, b.detection.ids, return_indices=True)
    if shared.size < 0.8 * max(a.detection.ids.size, b.detection.ids.size):
        return False
    d = np.linalg.norm(a.detection.corners_px[ia] - b.detection.corners_px[ib], axis=1)
    return bool(np.median(d) < duplicate_px)
