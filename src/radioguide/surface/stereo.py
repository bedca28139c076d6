"""Tissue depth from a calibrated stereo pair: rectify, semi-global matching, WLS filtering.

Semi-global block matching (H. Hirschmuller, "Stereo processing by semiglobal matching and
mutual information", TPAMI 2008) as ``cv2.StereoSGBM``, with the left-right consistent
weighted-least-squares disparity filter of ``cv2.ximgproc`` (D. Min et al., "Fast global image
smoothing based on weighted least squares", TIP 2014). The disparity lives on the rectified
grid; it is resampled at each original left pixel's rectified position and lifted to the
left camera frame, so the depth map shares the left image's pixels with the tracker.

OpenCV's fast SGBM modes aggregate the matching costs along paths that run down the image
only (``MODE_SGBM_3WAY``: from above and from the sides), so on tissue whose depth changes
down the image the smoothness term pulls each disparity towards the rows above it: on the
phantom's tilted tissue it came out 0.14-0.23 px too large (depth about 1 % short, against
0.03 px for the eight-path ``MODE_HH`` at five times the cost). With ``symmetric`` the pair is
matched once more upside down, where the pull is reversed (-0.10 px), and the two are
averaged (0.03 px, at twice the cost).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.stereo import Rectification, StereoRig
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["RectifiedGrid", "StereoConfig", "StereoDepth"]

# rows matched beyond a band's edges on each side (their disparities are dropped)
_BAND_CONTEXT = 16


@dataclass(frozen=True)
class StereoConfig:
    """Matcher settings.

    Attributes:
        min_depth_mm: Nearest depth searched (sets the largest disparity).
        max_depth_mm: Farthest depth kept.
        block_size: SGBM block size, px (odd).
        uniqueness: SGBM uniqueness ratio, percent.
        wls: Apply the WLS filter (False: plain SGBM, the baseline).
        wls_lambda: WLS smoothness weight.
        wls_sigma: WLS colour sensitivity.
        max_lr_difference_px: Largest left-right disparity disagreement kept, px.
        downscale: Match at 1/downscale of the resolution (1 or 2), for speed.
        symmetric: Match the pair upside down as well and average the two (module docstring):
            no bias from the paths' direction, at twice the cost. Where the two differ by
            more than ``max_lr_difference_px`` the pixel is unknown; where only one matched,
            it is kept.
    """

    min_depth_mm: float = 30.0
    max_depth_mm: float = 400.0
    block_size: int = 5
    uniqueness: int = 5
    wls: bool = True
    wls_lambda: float = 8000.0
    wls_sigma: float = 1.2
    max_lr_difference_px: float = 1.0
    downscale: int = 1
    symmetric: bool = True


class RectifiedGrid:
    """A rig's rectification and the way back from the rectified grid to the left image.

    Args:
        rig: The calibrated pair.
    """

    def __init__(self, rig: StereoRig) -> None:
        self.rig = rig
        self.rect: Rectification = rig.rectify(alpha=0.0)
        cam = rig.left
        u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64),
                           np.arange(cam.height, dtype=np.float64))
        pix = np.column_stack([u.ravel(), v.ravel()]).reshape(-1, 1, 2)
        # where each original left pixel lands on the rectified grid
        rect_px = cv2.undistortPoints(pix, cam.K, cam.dist, R=self.rect.R1, P=self.rect.P1)
        self.left_to_rect = rect_px.reshape(cam.height, cam.width, 2).astype(np.float32)
        self._z_factor: NDArray[np.float32] | None = None

    def left_depth(self, disparity: NDArray[np.float32], min_depth_mm: float = 0.0,
                   max_depth_mm: float = np.inf, rows: tuple[int, int] | None = None
                   ) -> NDArray[np.float32]:
        """Depth on the left image's grid from a rectified-grid disparity.

        Args:
            disparity: (H, W) rectified left disparity, px (NaN or <= 0 where unknown).
            min_depth_mm: Nearest depth kept.
            max_depth_mm: Farthest depth kept.
            rows: Only the left image's rows ``top .. bottom - 1`` (the others 0).

        Returns:
            (H, W) float32 z in the left camera frame, mm, 0 where unknown.
        """
        if rows is not None:
            out = np.zeros(self.left_to_rect.shape[:2], np.float32)
            out[rows[0]:rows[1]] = self._depth_rows(disparity, min_depth_mm, max_depth_mm,
                                                    slice(*rows))
            return out
        return self._depth_rows(disparity, min_depth_mm, max_depth_mm, slice(None))

    def _depth_rows(self, disparity: NDArray[np.float32], min_depth_mm: float,
                    max_depth_mm: float, rows: slice) -> NDArray[np.float32]:
        """:meth:`left_depth` on a slice of the left image's rows."""
        m = self.left_to_rect[rows]
        # sample at each left pixel's rectified position; nearest keeps holes and edges sharp
        d = cv2.remap(np.asarray(disparity, np.float32), m[..., 0], m[..., 1], cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
        P1 = self.rect.P1
        f, b = self.rect.focal_px, self.rect.baseline_mm
        # left = R1^T rect, so z_left = R1[:, 2] . p_rect with p_rect = z_rect (x', y', 1):
        # the per-pixel factor (x', y', 1) . R1[:, 2] depends on the grid only (cached)
        if self._z_factor is None:
            full, r = self.left_to_rect, self.rect.R1[:, 2]
            self._z_factor = ((full[..., 0] - P1[0, 2]) / f * r[0]
                              + (full[..., 1] - P1[1, 2]) / P1[1, 1] * r[1] + r[2]
                              ).astype(np.float32)
        with np.errstate(invalid="ignore", divide="ignore"):
            z_left = np.float32(f * b) / d * self._z_factor[rows]
        ok = (d > 0) & (z_left >= min_depth_mm) & (z_left <= max_depth_mm)
        return np.where(ok, z_left, np.float32(0.0))


class StereoDepth:
    """Depth maps from stereo pairs of one rig (rectification computed once).

    Args:
        rig: The calibrated pair.
        config: Matcher settings.
    """

    def __init__(self, rig: StereoRig, config: StereoConfig | None = None) -> None:
        self.rig = rig
        self.config = config or StereoConfig()
        if self.config.downscale not in (1, 2):
            raise DataError("downscale must be 1 or 2")
        self.grid = RectifiedGrid(rig)
        self.rect = self.grid.rect
        f, b = self.rect.focal_px, self.rect.baseline_mm
        s = self.config.downscale
        max_disp = f * b / self.config.min_depth_mm / s
        self._num_disp = int(16 * np.ceil(max_disp / 16))
        self._matchers: dict[tuple[int, int], cv2.StereoSGBM] = {}

    def _matcher(self, min_disp: int, num_disp: int) -> cv2.StereoSGBM:
        """The SGBM matcher searching ``min_disp .. min_disp + num_disp`` (cached)."""
        key = (min_disp, num_disp)
        if key not in self._matchers:
            bs = self.config.block_size
            self._matchers[key] = cv2.StereoSGBM.create(
                minDisparity=min_disp, numDisparities=num_disp, blockSize=bs,
                P1=8 * 3 * bs * bs, P2=32 * 3 * bs * bs, disp12MaxDiff=1,
                uniquenessRatio=self.config.uniqueness, speckleWindowSize=100, speckleRange=2,
                mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
        return self._matchers[key]

    def _search_range(self, depth_range_mm: tuple[float, float] | None) -> tuple[int, int]:
        """(min disparity, number of disparities) at the matching scale for a depth range."""
        if depth_range_mm is None:
            return 0, self._num_disp
        fb = self.rect.focal_px * self.rect.baseline_mm / self.config.downscale
        near = max(float(depth_range_mm[0]), self.config.min_depth_mm)
        far = min(float(depth_range_mm[1]), self.config.max_depth_mm)
        lo = max(0, int(np.floor(fb / far)) - 1)
        num = 16 * int(np.ceil((fb / near + 1 - lo) / 16))
        return (0, self._num_disp) if lo + num > self._num_disp else (lo, num)

    def _rect_band(self, rows: tuple[int, int] | None) -> tuple[int, int, int, int]:
        """Rectified rows to match for left-image rows ``rows`` and, within them, to keep.

        Returns:
            ``(match_top, match_bottom, keep_top, keep_bottom)``: the rows given to SGBM carry
            ``_BAND_CONTEXT`` more on each side (within the image), whose disparities are
            dropped: matching costs near a cut edge lack their neighbours.
        """
        h = self.rect.map_left[0].shape[0]
        if rows is None:
            return 0, h, 0, h
        top, bottom = max(0, int(rows[0])), min(self.rig.left.height, int(rows[1]))
        if bottom <= top:
            raise DataError("stereo rows: the band is empty")
        y = self.grid.left_to_rect[top:bottom, :, 1]
        keep_top = int(np.clip(np.floor(np.nanmin(y)), 0, h))
        keep_bottom = int(np.clip(np.ceil(np.nanmax(y)) + 1, keep_top + 1, h))
        step = self.config.downscale
        match_top = max(0, keep_top - _BAND_CONTEXT) // step * step
        match_bottom = min(h, -(-(keep_bottom + _BAND_CONTEXT) // step) * step)
        return match_top, match_bottom, keep_top, keep_bottom

    def _match(self, lr: NDArray[np.uint8], rr: NDArray[np.uint8], min_disp: int,
               num_disp: int, cross_check: bool) -> NDArray[np.float32]:
        """SGBM (and WLS) disparity of a rectified pair at the matching scale, NaN unmatched."""
        cfg = self.config
        matcher = self._matcher(min_disp, num_disp)
        disp_l = matcher.compute(lr, rr)
        unmatched = disp_l < 16 * min_disp
        if cfg.wls:
            wls = (cv2.ximgproc.createDisparityWLSFilter(matcher) if cross_check
                   else cv2.ximgproc.createDisparityWLSFilterGeneric(False))
            wls.setLambda(cfg.wls_lambda)
            wls.setSigmaColor(cfg.wls_sigma)
            if cross_check:
                disp_r = cv2.ximgproc.createRightMatcher(matcher).compute(rr, lr)
                wls.setLRCthresh(int(round(cfg.max_lr_difference_px * 16)))
                filtered = wls.filter(disp_l, lr, disparity_map_right=disp_r)
                unmatched |= wls.getConfidenceMap() < 128  # inconsistent left and right
            else:  # SGBM's own left-right check (disp12MaxDiff) marked the inconsistent ones
                filtered = wls.filter(disp_l, lr)
            disp = filtered.astype(np.float32) / 16.0
        else:
            disp = disp_l.astype(np.float32) / 16.0
        disp[unmatched | (disp <= 0)] = np.nan
        return disp

    def _disparity(self, left: NDArray[np.uint8], right: NDArray[np.uint8],
                   depth_range_mm: tuple[float, float] | None = None,
                   cross_check: bool = True, rows: tuple[int, int] | None = None
                   ) -> NDArray[np.float32]:
        """Rectified-grid disparity in full-resolution pixels (NaN where unknown)."""
        cfg = self.config
        top, bottom, keep_top, keep_bottom = self._rect_band(rows)
        ml, mr = self.rect.map_left, self.rect.map_right
        lr = cv2.remap(left, ml[0][top:bottom], ml[1][top:bottom], cv2.INTER_LINEAR)
        rr = cv2.remap(right, mr[0][top:bottom], mr[1][top:bottom], cv2.INTER_LINEAR)
        if cfg.downscale == 2:
            lr, rr = cv2.pyrDown(lr), cv2.pyrDown(rr)
        min_disp, num_disp = self._search_range(depth_range_mm)
        disp = self._match(lr, rr, min_disp, num_disp, cross_check)
        if cfg.symmetric:
            turned = self._match(lr[::-1].copy(), rr[::-1].copy(), min_disp, num_disp,
                                 cross_check)[::-1]
            both = np.isfinite(disp) & np.isfinite(turned)
            agree = both & (np.abs(disp - turned) <= cfg.max_lr_difference_px / cfg.downscale)
            disp = np.where(agree, 0.5 * (disp + turned),
                            np.where(both, np.nan, np.fmax(disp, turned))).astype(np.float32)
        if cfg.downscale == 2:
            disp = cv2.resize(disp, (disp.shape[1] * 2, disp.shape[0] * 2),
                              interpolation=cv2.INTER_NEAREST) * 2.0
        if (top, bottom) == (0, self.rect.map_left[0].shape[0]):
            return disp
        full = np.full(self.rect.map_left[0].shape, np.nan, np.float32)
        full[keep_top:keep_bottom] = disp[keep_top - top:keep_bottom - top]
        return full

    def compute(self, left: NDArray[np.uint8], right: NDArray[np.uint8],
                depth_range_mm: tuple[float, float] | None = None,
                cross_check: bool = True, rows: tuple[int, int] | None = None
                ) -> SurfaceEstimate:
        """Depth of a stereo pair in the left camera.

        Args:
            left: (H, W, 3) uint8 RGB left image (unrectified, as captured).
            right: The right image, same size.
            depth_range_mm: Search only the disparities of depths in (near, far), mm (e.g.
                those an earlier surface spans, with a margin); None: the configured range.
                Depths outside it (nearer tools) are left unknown. SGBM's cost is about
                proportional to the disparities searched.
            cross_check: Match the right view against the left too and keep only consistent
                pixels (the WLS filter's confidence); False leaves the left-right check to
                SGBM itself (``disp12MaxDiff = 1``), about half the cost.
            rows: Match only the left image's rows ``top .. bottom - 1`` (the rectified rows
                they land on; e.g. where the probe senses): the rest of the surface is left
                unknown, for :class:`~radioguide.surface.fusion.DepthFusion` to keep as it
                was. SGBM's cost is about proportional to the rows matched.

        Returns:
            The surface on the left image's pixel grid.

        Raises:
            DataError: If the images differ in size from each other or the calibration, or
                ``rows`` is empty.
        """
        cam = self.rig.left
        for name, img in (("left", left), ("right", right)):
            if img.shape[:2] != (cam.height, cam.width):
                raise DataError(f"{name} image is {img.shape[1]} x {img.shape[0]} px but the "
                                f"calibration is {cam.width} x {cam.height}")
        gray_l = cv2.cvtColor(np.ascontiguousarray(left), cv2.COLOR_RGB2GRAY)
        gray_r = cv2.cvtColor(np.ascontiguousarray(right), cv2.COLOR_RGB2GRAY)
        disp = self._disparity(gray_l, gray_r, depth_range_mm, cross_check, rows)
        near, far = self.config.min_depth_mm, self.config.max_depth_mm
        if depth_range_mm is not None:  # what lies beyond matches at the search's ends
            near, far = max(near, depth_range_mm[0]), min(far, depth_range_mm[1])
        band = None if rows is None else (max(0, int(rows[0])), min(cam.height, int(rows[1])))
        depth = self.grid.left_depth(disp, near, far, band)
        return SurfaceEstimate(depth, cam, "stereo" if self.config.wls else "sgbm")
