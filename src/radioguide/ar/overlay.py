"""The surgeon's view: probe axis, sensing point, footprint, count rate and the gamma map.

The gamma map is drawn with a perceptually uniform colour map (matplotlib's ``inferno`` by
default: brightness rises monotonically with the value, readable in grey and by colour-blind
viewers), transparent below a display threshold so normal tissue stays visible; hot spots get
a ring and their target-to-background ratio. When the tracker has lost the probe a banner says
so: nothing is drawn where the probe is not known.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.gamma_map import GammaMap, HotSpot
from radioguide.gamma.mosaic import GammaMosaic
from radioguide.geometry.camera import PinholeCamera
from radioguide.sensing.footprint import Footprint
from radioguide.sensing.intersect import SensingResult

__all__ = ["ArStyle", "draw_ar"]


@dataclass(frozen=True)
class ArStyle:
    """Overlay styling.

    Attributes:
        colormap: A matplotlib colour map name (perceptually uniform ones: inferno, magma,
            viridis, cividis).
        map_alpha: Opacity of the gamma map at its hottest.
        show_above_tbr: The map is transparent below this multiple of the background.
        axis_colour: RGB of the probe axis.
        point_colour: RGB of the sensing point.
        footprint_colour: RGB of the footprint ellipse.
        hot_colour: RGB of the hot-spot rings.
        line_px: Line width, px.
    """

    colormap: str = "inferno"
    map_alpha: float = 0.6
    show_above_tbr: float = 1.3
    axis_colour: tuple[int, int, int] = (0, 230, 255)
    point_colour: tuple[int, int, int] = (0, 255, 0)
    footprint_colour: tuple[int, int, int] = (255, 255, 0)
    hot_colour: tuple[int, int, int] = (255, 64, 255)
    line_px: int = 2


@functools.lru_cache(maxsize=8)
def _lut(name: str) -> NDArray[np.uint8]:
    """(256, 3) uint8 RGB table of a matplotlib colour map."""
    from matplotlib import colormaps

    return (colormaps[name](np.linspace(0, 1, 256))[:, :3] * 255).astype(np.uint8)


def _draw_map(img: NDArray[np.uint8], camera: PinholeCamera, gmap: GammaMap,
              T_cam_ref: NDArray[np.float64] | None, style: ArStyle,
              tool_mask: NDArray[np.bool_] | None = None, top_tbr: float | None = None
              ) -> None:
    """Paint one map's cells above ``show_above_tbr`` times its background.

    Colours run up to ``top_tbr`` times the background (default: the map's highest cell).
    """
    values = gmap.values()
    bg = gmap.background()
    if not math.isfinite(bg) or bg <= 0:
        return
    ok = np.isfinite(values) & (values >= style.show_above_tbr * bg)
    if not ok.any():
        return
    pts = gmap.points[ok]
    if T_cam_ref is not None:
        pts = pts @ T_cam_ref[:3, :3].T + T_cam_ref[:3, 3]
    px = camera.project(pts)
    inside = camera.in_image(px)
    if not inside.any():
        return
    h, w = img.shape[:2]
    s = gmap.step
    level = np.zeros((h // s + 1, w // s + 1), np.float32)
    cover = np.zeros_like(level)
    top = float(np.nanmax(values[ok])) / bg if top_tbr is None else top_tbr
    scaled = np.clip((values[ok] / bg - style.show_above_tbr)
                     / max(top - style.show_above_tbr, 1e-6), 0, 1)
    u = np.clip((px[inside, 0] / s).astype(int), 0, level.shape[1] - 1)
    v = np.clip((px[inside, 1] / s).astype(int), 0, level.shape[0] - 1)
    np.maximum.at(level, (v, u), scaled[inside].astype(np.float32))
    cover[v, u] = 1.0
    kernel = np.ones((3, 3), np.uint8)
    level = cv2.dilate(level, kernel)
    cover = cv2.dilate(cover, kernel)
    # colour and opacity on the map's grid, then up to the image (cheap: the grid is step^2
    # times smaller); only the grid's box around the covered cells, one cell wider each way
    # (beyond it the opacity is zero, and so is its interpolation)
    rows, cols = np.nonzero(cover.max(axis=1) > 0)[0], np.nonzero(cover.max(axis=0) > 0)[0]
    g0, g1 = max(int(rows[0]) - 1, 0), min(int(rows[-1]) + 2, level.shape[0])
    k0, k1 = max(int(cols[0]) - 1, 0), min(int(cols[-1]) + 2, level.shape[1])
    level, cover = level[g0:g1, k0:k1], cover[g0:g1, k0:k1]
    colours = np.ascontiguousarray(_lut(style.colormap)[(level * 255).astype(np.uint8)])
    alpha = (style.map_alpha * cover * (0.35 + 0.65 * level)).astype(np.float32)
    size = (level.shape[1] * s, level.shape[0] * s)
    y0, x0 = g0 * s, k0 * s
    y1, x1 = min(y0 + size[1], h), min(x0 + size[0], w)
    if y1 <= y0 or x1 <= x0:
        return
    colours = cv2.resize(colours, size, interpolation=cv2.INTER_LINEAR)[:y1 - y0, :x1 - x0]
    alpha = cv2.resize(alpha, size, interpolation=cv2.INTER_LINEAR)[:y1 - y0, :x1 - x0]
    if tool_mask is not None:  # never paint the map over the instruments
        alpha[tool_mask[y0:y1, x0:x1]] = 0.0
    img[y0:y1, x0:x1] = cv2.blendLinear(np.ascontiguousarray(colours),
                                        np.ascontiguousarray(img[y0:y1, x0:x1]), alpha,
                                        1.0 - alpha)


def _label(img: NDArray[np.uint8], text: str, org: tuple[int, int], scale: float = 0.55,
           colour: tuple[int, int, int] = (255, 255, 255)) -> None:
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def draw_ar(rgb: NDArray[np.uint8], camera: PinholeCamera, detected: bool,
            tip_mm: NDArray[np.float64] | None, sensing: SensingResult | None,
            footprint: Footprint | None, rate_cps: float | None,
            gamma_map: GammaMap | GammaMosaic | None = None,
            hot_spots: list[HotSpot] | None = None,
            T_cam_ref: NDArray[np.float64] | None = None, style: ArStyle | None = None,
            tool_mask: NDArray[np.bool_] | None = None,
            background_cps: float | None = None) -> NDArray[np.uint8]:
    """Draw the AR view on a copy of the frame.

    Args:
        rgb: (H, W, 3) uint8 RGB left frame.
        camera: The left camera.
        detected: Whether the probe was found in this frame.
        tip_mm: (3,) probe tip (camera frame), when detected.
        sensing: The sensing point, when computed.
        footprint: The collimator footprint, when computed.
        rate_cps: The current count rate (None: no reading yet).
        gamma_map: The accumulated map (drawn under everything else); of a mosaic, every
            patch's part in view, on one colour scale.
        hot_spots: Hot spots of the map (reference frame: a mosaic's tissue frame).
        T_cam_ref: (4, 4) reference to current camera (None: the camera has not moved).
        style: Styling.
        tool_mask: (H, W) True on instruments: the gamma map is not drawn there.
        background_cps: A measured background rate: the readout then gives the rate as a
            multiple of it too.

    Returns:
        The annotated (H, W, 3) RGB image.
    """
    st = style or ArStyle()
    img = rgb.copy()
    h, w = img.shape[:2]
    if isinstance(gamma_map, GammaMosaic):
        top = gamma_map.max_tbr
        T = np.eye(4) if T_cam_ref is None else T_cam_ref
        for patch, T_tissue_patch in zip(gamma_map.patches, gamma_map.T_tissue_patch,
                                         strict=True):
            _draw_map(img, camera, patch, T @ T_tissue_patch, st, tool_mask,
                      top if math.isfinite(top) else None)
    elif gamma_map is not None:
        _draw_map(img, camera, gamma_map, T_cam_ref, st, tool_mask)
    for k, hs in enumerate(hot_spots or []):
        p = hs.position_mm if T_cam_ref is None else T_cam_ref[:3, :3] @ hs.position_mm + \
            T_cam_ref[:3, 3]
        px = camera.project(p)
        if camera.in_image(px):
            c = (int(round(px[0])), int(round(px[1])))
            cv2.circle(img, c, 14, st.hot_colour, st.line_px, cv2.LINE_AA)
            _label(img, f"H{k + 1} {hs.tbr:.1f}x", (c[0] + 16, c[1] - 10), 0.5, st.hot_colour)
    if detected and tip_mm is not None:
        tip_px = camera.project(tip_mm)
        if footprint is not None:
            (cx, cy), (ew, eh), ang = footprint.ellipse
            cv2.ellipse(img, ((cx, cy), (ew, eh), ang), st.footprint_colour, st.line_px,
                        cv2.LINE_AA)
        if sensing is not None and sensing.found and np.all(np.isfinite(tip_px)):
            a = (int(round(tip_px[0])), int(round(tip_px[1])))
            b = (int(round(sensing.pixel_left[0])), int(round(sensing.pixel_left[1])))
            cv2.line(img, a, b, st.axis_colour, st.line_px, cv2.LINE_AA)
            cv2.drawMarker(img, b, st.point_colour, cv2.MARKER_CROSS, 18, st.line_px + 1,
                           cv2.LINE_AA)
            _label(img, f"{sensing.distance_mm:.0f} mm", (b[0] + 10, b[1] + 18), 0.5,
                   st.point_colour)
        elif sensing is not None and not sensing.found:
            _label(img, f"no sensing point: {sensing.reason}", (10, h - 14), 0.5, (255, 200, 0))
    else:
        cv2.rectangle(img, (0, 0), (w, 34), (160, 0, 0), -1)
        _label(img, "PROBE NOT VISIBLE - no sensing point", (10, 23), 0.65)
    # count-rate readout, top right: number and a bar on a log scale
    x0, y0 = w - 190, 44
    cv2.rectangle(img, (x0 - 8, y0 - 26), (w - 8, y0 + 22), (0, 0, 0), -1)
    if rate_cps is None:
        _label(img, "counts: --", (x0, y0))
    else:
        text = f"{rate_cps:5.0f} cps"
        if background_cps is not None and background_cps > 0:
            text += f"  {rate_cps / background_cps:4.1f}x bg"
        _label(img, text, (x0, y0), 0.65 if background_cps is None else 0.55)
        frac = float(np.clip(math.log10(max(rate_cps, 1.0)) / 4.0, 0, 1))
        cv2.rectangle(img, (x0, y0 + 8), (x0 + int(170 * frac), y0 + 16), (255, 140, 0), -1)
    return img
