"""A gamma map over all the tissue the camera has explored: patches in one tissue frame.

A :class:`~radioguide.gamma.gamma_map.GammaMap` holds the surface of one view. When the surgeon
moves the camera to the next site, that view's cells no longer lie under the probe. The mosaic
adds a patch for a view that shows new tissue (the pipeline offers it the views the camera
rests on): the view's surface (stereo or learned depth, in its own camera) becomes a map of its
own, placed in the tissue frame with the view's registration ``T_tissue_cam``
(:class:`~radioguide.gamma.anchoring.FrameAnchor`: image features lifted to 3D with the
surface). The tissue frame is the first patch's camera
frame, the session's reference view. A new patch keeps only cells that no earlier patch holds
(no earlier patch's known cell where the new cell projects into that patch's view, within
``overlap_mm``), so each piece of tissue has its cells in one patch and no reading counts twice
there.

Each reading, brought into the tissue frame, is spread over every patch its footprint reaches.
Hot spots are found in each patch and brought into the tissue frame; the stronger of two
closer than a hot spot's separation is kept. Because a site's cells stay in the patch that
first saw them, in the frame the registration gave it, the map of a site comes back in place
when the camera returns: the registration to the reference and its keyframes puts the camera
back where the site's patch was drawn from.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.gamma_map import GammaMap
from radioguide.gamma.hot_spots import HotSpot
from radioguide.geometry.se3 import apply_transform, invert_transform
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["GammaMosaic"]

_SEPARATION_MM = 12.0  # hot spots of two patches closer than this are one (hot_spots's)
_MIN_NEW_SHARE = 0.3  # a view adds a patch when this share of its cells no patch's view shows


def _view_cells(surface: SurfaceEstimate, step: int, tissue_mask: NDArray[np.bool_] | None
                ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """A view's would-be cells (every ``step``-th pixel, as ``GammaMap`` takes them) with depth.

    Returns:
        (N, 2) their pixels (u, v) and (N, 3) their surface points, the view's camera frame.
    """
    h, w = surface.depth.shape
    vs, us = np.mgrid[step // 2:h:step, step // 2:w:step]
    depth = surface.depth[vs, us].astype(np.float64)
    ok = depth > 0
    if tissue_mask is not None:
        ok &= tissue_mask[vs, us]
    pixels = np.stack([us[ok], vs[ok]], axis=-1).astype(np.intp)
    return pixels, surface.camera.backproject(pixels.astype(np.float64), depth[ok])


def _cells_at(gm: GammaMap, points: NDArray[np.float64]
              ) -> tuple[NDArray[np.bool_], NDArray[np.intp], NDArray[np.intp]]:
    """The grid cell each point (N, 3, the map's camera frame) projects to.

    Returns:
        (N,) whether it falls on the grid in front of the camera, and its row and column
        (-1 where not).
    """
    px = gm.camera.project(points)
    ok = np.all(np.isfinite(px), axis=1) & (points[:, 2] > 0)
    i = np.full(len(points), -1, np.intp)
    j = np.full(len(points), -1, np.intp)
    i[ok] = np.round((px[ok, 1] - gm.step // 2) / gm.step).astype(np.intp)
    j[ok] = np.round((px[ok, 0] - gm.step // 2) / gm.step).astype(np.intp)
    rows, cols = gm.grid_shape
    ok &= (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
    return ok, i, j


class GammaMosaic:
    """Patches of gamma map over the explored tissue, in the first patch's camera frame.

    Args:
        first: The map of the reference view (its camera frame is the tissue frame).
        overlap_mm: A new patch's cell is left out where an earlier patch's known cell lies
            on its line of sight (the cell its point projects to) within this: lenient, as
            the keyframes' registrations differ by a few millimetres.
    """

    def __init__(self, first: GammaMap, overlap_mm: float = 10.0) -> None:
        self.patches: list[GammaMap] = [first]
        self.T_tissue_patch: list[NDArray[np.float64]] = [np.eye(4)]
        self.overlap_mm = float(overlap_mm)

    @property
    def first(self) -> GammaMap:
        """The reference view's patch."""
        return self.patches[0]

    def _held(self, points_tissue: NDArray[np.float64]
              ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Per point (N, 3), tissue frame: held by a patch, and seen by a patch's view.

        Held: a patch has a known cell within ``overlap_mm`` where the point projects into
        its view. Seen: the point projects into a patch's image (held or in one of its holes:
        what its probe or a stereo gap hid there is not new tissue).
        """
        held = np.zeros(len(points_tissue), bool)
        seen = np.zeros(len(points_tissue), bool)
        for gm, T in zip(self.patches, self.T_tissue_patch, strict=True):
            p = apply_transform(invert_transform(T), points_tissue)
            ok, i, j = _cells_at(gm, p)
            seen |= ok
            near = np.zeros(len(p), bool)
            with np.errstate(invalid="ignore"):
                near[ok] = np.linalg.norm(gm.points[i[ok], j[ok]] - p[ok], axis=1) \
                    <= self.overlap_mm
            held |= near
        return held, seen

    def add_patch(self, surface: SurfaceEstimate, T_tissue_cam: NDArray[np.float64],
                  tissue_mask: NDArray[np.bool_] | None = None) -> GammaMap | None:
        """Add a view's surface as a patch where it shows tissue no patch holds.

        Args:
            surface: The view's surface, in its own camera.
            T_tissue_cam: (4, 4) its registration: its camera to the tissue frame.
            tissue_mask: Optional (H, W) tissue pixels (tools excluded).

        Returns:
            The new patch, or None when under 30 % of its cells lie outside every patch's
            view (holes of a view, where its probe or a stereo gap hid the tissue, are not
            new: a patch per filled hole would cut a site up).
        """
        first = self.first
        pixels, points = _view_cells(surface, first.step, tissue_mask)
        if not len(points):
            return None
        held, seen = self._held(apply_transform(T_tissue_cam, points))
        if np.mean(~seen) < _MIN_NEW_SHARE:
            return None
        mask = np.ones(surface.depth.shape, bool) if tissue_mask is None else tissue_mask.copy()
        mask[pixels[held, 1], pixels[held, 0]] = False
        patch = GammaMap(surface, first.model, first.step, mask, first.sharpness,
                         first.prior_weight, first.background_cps, first.coverage_depth_mm)
        self.patches.append(patch)
        self.T_tissue_patch.append(np.asarray(T_tissue_cam, np.float64).copy())
        return patch

    def fill_holes(self, surface: SurfaceEstimate, T_tissue_cam: NDArray[np.float64],
                   tissue_mask: NDArray[np.bool_] | None = None) -> int:
        """Give the patches' unknown cells the tissue a registered view shows there.

        A patch's view has holes where its probe (or a stereo gap) hid the tissue; a source
        under one could only be marked beside it. The view's surface points (``tissue_mask``:
        tools excluded) that fall on a patch's unknown cell, and that no other patch holds,
        become that cell (at the point's depth along the cell's ray).

        Args:
            surface: The view's surface, in its own camera.
            T_tissue_cam: (4, 4) its registration.
            tissue_mask: Optional (H, W) tissue pixels.

        Returns:
            Cells filled.
        """
        _, points = _view_cells(surface, self.first.step, tissue_mask)
        if not len(points):
            return 0
        pts = apply_transform(T_tissue_cam, points)
        held, _ = self._held(pts)
        pts = pts[~held]
        filled = 0
        for gm, T in zip(self.patches, self.T_tissue_patch, strict=True):
            p = apply_transform(invert_transform(T), pts)
            ok, i, j = _cells_at(gm, p)
            i, j, z = i[ok], j[ok], p[ok, 2]
            hole = ~gm.known[i, j]
            if not hole.any():
                continue
            view = np.zeros((gm.camera.height, gm.camera.width), np.float32)
            mask = np.zeros(view.shape, bool)
            cell_px = gm.pixels[i[hole], j[hole]].astype(np.intp)
            view[cell_px[:, 1], cell_px[:, 0]] = z[hole]
            mask[cell_px[:, 1], cell_px[:, 0]] = True
            before = int(gm.known.sum())
            gm.update_surface(SurfaceEstimate(view, gm.camera, "filled"), mask)
            filled += int(gm.known.sum()) - before
        return filled

    def add_reading(self, counts: int, dwell_s: float, tip_mm: NDArray[np.float64],
                    axis_dir: NDArray[np.float64], distance_mm: float,
                    T_tissue_cam: NDArray[np.float64] | None = None) -> bool:
        """Deposit one reading on every patch it reaches (see ``GammaMap.add_reading``).

        Args:
            counts: Counts over the dwell.
            dwell_s: Dwell, s.
            tip_mm: (3,) probe tip, current camera frame.
            axis_dir: (3,) probe axis, current camera frame.
            distance_mm: Tip-to-surface distance along the axis.
            T_tissue_cam: (4, 4) current camera to tissue frame (None: the reference camera).

        Returns:
            Whether any patch took it.
        """
        T = np.eye(4) if T_tissue_cam is None else T_tissue_cam
        took = False
        for gm, T_tissue_patch in zip(self.patches, self.T_tissue_patch, strict=True):
            T_patch_cam = invert_transform(T_tissue_patch) @ T
            took |= gm.add_reading(counts, dwell_s, tip_mm, axis_dir, distance_mm, T_patch_cam)
        return took

    def hot_spots(self, tbr: float = 2.0, alpha: float = 1e-3, second_pass: bool = True
                  ) -> list[HotSpot]:
        """Every patch's hot spots in the tissue frame, hottest first.

        Positions and sources are in the tissue frame; ``pixel`` stays the patch's reference
        image pixel. Of two closer than 12 mm (from two patches at their seam) the hotter is
        kept.
        """
        found = []
        for gm, T in zip(self.patches, self.T_tissue_patch, strict=True):
            for hs in gm.hot_spots(tbr, alpha, second_pass=second_pass):
                found.append(replace(hs, position_mm=apply_transform(T, hs.position_mm),
                                     source_mm=apply_transform(T, hs.source_mm)))
        kept: list[HotSpot] = []
        for hs in sorted(found, key=lambda s: -s.peak_cps):
            if all(np.linalg.norm(hs.position_mm - k.position_mm) > _SEPARATION_MM
                   for k in kept):
                kept.append(hs)
        return kept

    def rebuild(self) -> None:
        """Spread every patch's readings again on its cells (``GammaMap.rebuild``)."""
        for gm in self.patches:
            gm.rebuild()

    def clear(self) -> None:
        """Forget every reading (the patches stay)."""
        for gm in self.patches:
            gm.clear()

    @property
    def background_cps(self) -> float | None:
        """The measured background rate the patches use (None: each estimates its own)."""
        return self.first.background_cps

    @background_cps.setter
    def background_cps(self, cps: float | None) -> None:
        for gm in self.patches:
            gm.background_cps = cps

    @property
    def max_tbr(self) -> float:
        """The highest cell value over the background, over every patch (NaN: none read)."""
        best = math.nan
        for gm in self.patches:
            bg = gm.background()
            v = gm.values()
            if math.isfinite(bg) and bg > 0 and np.isfinite(v).any():
                top = float(np.nanmax(v)) / bg
                best = top if not math.isfinite(best) else max(best, top)
        return best
