"""Structured-light depth: Gray code with inverse patterns, three-step phase shift, triangulation.

The pattern stack is OpenCV's ``cv2.structured_light.GrayCodePattern`` (per bit the pattern
then its inverse, columns then rows, most significant bit first, reflected binary code), then a
white and a black image, then three fringes ``0.5 + 0.5 cos(2 pi u / period + 2 pi k / 3)``
and their inverses (the names of :func:`radioguide.sim.structured_light.pattern_stack`).

- Gray code (Q. Xu et al., "Robust Gray-code decoding", thesis ch. 5): a bit is 1 where the
  pattern is brighter than its inverse; bits closer than a contrast threshold, and pixels
  the projector does not light (white - black), are uncertain.
- Phase: the wrapped phase of the three fringes from the pattern-minus-inverse differences,
  ``atan2(sqrt(3) (D2 - D1), 2 D0 - D1 - D2)``, unwrapped by the Gray-code column: a sub-pixel
  projector column. The modulation depth of thesis Eq. (modulation),
  ``T = 2 sqrt(2) / 3 * sqrt((I1 - I2)^2 + (I2 - I3)^2 + (I1 - I3)^2)`` (twice the fringe
  amplitude), marks pixels below a threshold as uncertain.
- Triangulation camera-projector (ray against the plane of the projector column) or
  camera-camera (left and right pixels with the same projector pixel, ``cv2.triangulatePoints``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.stereo import StereoRig
from radioguide.surface.depth_map import SurfaceEstimate
from radioguide.surface.stereo import RectifiedGrid

__all__ = [
    "ProjectorCodes",
    "read_pattern_folder",
    "StructuredLightConfig",
    "decode_gray_code",
    "decode_phase",
    "decode_projector",
    "depth_from_projector",
    "depth_from_stereo_codes",
]


@dataclass(frozen=True)
class StructuredLightConfig:
    """Decoder settings (grey levels 0-255).

    Attributes:
        projector_width: Projector columns.
        projector_height: Projector rows.
        phase_period_px: Fringe period, projector pixels.
        min_lit: Smallest white - black difference of a lit pixel.
        min_bit_contrast: Smallest |pattern - inverse| of a certain bit.
        min_modulation: Smallest modulation depth T of a certain phase.
    """

    projector_width: int = 1024
    projector_height: int = 768
    phase_period_px: float = 32.0
    min_lit: float = 20.0
    min_bit_contrast: float = 4.0
    min_modulation: float = 20.0


@dataclass
class ProjectorCodes:
    """Per camera pixel, the projector pixel that lights it.

    Attributes:
        column: (H, W) projector column, float64 (sub-pixel with the phase), NaN if uncertain.
        row: (H, W) projector row (integer-valued), NaN if uncertain.
        modulation: (H, W) modulation depth T (NaN without phase images).
    """

    column: NDArray[np.float64]
    row: NDArray[np.float64]
    modulation: NDArray[np.float64]

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Pixels with a certain column and row."""
        return np.isfinite(self.column) & np.isfinite(self.row)


def read_pattern_folder(folder: str | os.PathLike[str]) -> dict[str, NDArray[np.uint8]]:
    """Structured-light captures named after their patterns (``gray_col_00.png``, ...), grey.

    Raises:
        DataError: Not a folder, an unreadable image, or no ``white`` and ``black`` captures.
    """
    root = Path(folder)
    if not root.is_dir():
        raise DataError(f"{root}: not a folder of structured-light images")
    images = {}
    for p in sorted(root.glob("*.png")):
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise DataError(f"{p}: unreadable image")
        images[p.stem] = img
    if "white" not in images or "black" not in images:
        raise DataError(f"{root}: needs white.png, black.png and the gray_*.png patterns")
    return images


def _gray(images: Mapping[str, NDArray], name: str) -> NDArray[np.float64]:
    if name not in images:
        raise DataError(f"structured-light image {name!r} is missing")
    img = np.asarray(images[name])
    if img.ndim == 3:
        img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
    return img.astype(np.float64)


def _bits(width: int) -> int:
    return int(np.ceil(np.log2(width)))


def _gray_to_binary(gray: NDArray[np.int64], n_bits: int) -> NDArray[np.int64]:
    out = gray.copy()
    shift = 1
    while shift < n_bits:
        out ^= out >> shift
        shift <<= 1
    return out


def decode_gray_code(images: Mapping[str, NDArray], config: StructuredLightConfig | None = None,
                     coarse_col_bits: int = 0
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Projector column and row of every camera pixel from the Gray-code images.

    Args:
        images: Name -> image (grey or RGB): ``gray_col_00``, ``gray_col_00_inv``, ...,
            ``gray_row_..``, ``white``, ``black``.
        config: Decoder settings.
        coarse_col_bits: Leave out this many of the finest column bits (stripes a camera
            coarser than the projector blurs): the column is then the middle of the
            ``2**coarse_col_bits`` wide stripe the coarser bits give.

    Returns:
        ``(column, row)``: (H, W) float64, NaN where uncertain or unlit.
    """
    cfg = config or StructuredLightConfig()
    lit = (_gray(images, "white") - _gray(images, "black")) >= cfg.min_lit
    out = []
    for axis, size in (("col", cfg.projector_width), ("row", cfg.projector_height)):
        n = _bits(size)
        skip = min(max(coarse_col_bits, 0), n - 1) if axis == "col" else 0
        code = np.zeros(lit.shape, np.int64)
        certain = lit.copy()
        for k in range(n - skip):
            diff = _gray(images, f"gray_{axis}_{k:02d}") - _gray(images, f"gray_{axis}_{k:02d}_inv")
            code = (code << 1) | (diff > 0)
            certain &= np.abs(diff) >= cfg.min_bit_contrast
        value = (_gray_to_binary(code, n - skip) * 2**skip).astype(np.float64)
        value += (2**skip - 1) / 2.0
        value[~certain | (value >= size)] = np.nan
        out.append(value)
    return out[0], out[1]


def decode_phase(images: Mapping[str, NDArray]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Wrapped fringe phase and modulation depth.

    Args:
        images: Name -> image with ``phase_0..2`` and ``phase_0..2_inv``.

    Returns:
        ``(phase, modulation)``: (H, W) phase in [0, 2 pi) and the thesis's modulation depth T
        of the three fringes (grey levels).
    """
    i = [_gray(images, f"phase_{k}") for k in range(3)]
    d = [i[k] - _gray(images, f"phase_{k}_inv") for k in range(3)]
    phase = np.mod(np.arctan2(np.sqrt(3.0) * (d[2] - d[1]), 2.0 * d[0] - d[1] - d[2]), 2 * np.pi)
    modulation = 2.0 * np.sqrt(2.0) / 3.0 * np.sqrt(
        (i[0] - i[1]) ** 2 + (i[1] - i[2]) ** 2 + (i[0] - i[2]) ** 2)
    return phase, modulation


def decode_projector(images: Mapping[str, NDArray], config: StructuredLightConfig | None = None
                     ) -> ProjectorCodes:
    """Gray code unwrapped by the phase (when phase images are given): sub-pixel columns.

    Args:
        images: The captured stack (see :func:`decode_gray_code` and :func:`decode_phase`).
        config: Decoder settings.

    Returns:
        The codes; pixels whose modulation is under ``min_modulation`` are uncertain. The rows
        have no phase: every row bit must be read, so a camera coarser than the projector
        leaves rows unknown where columns are known (camera-projector triangulation needs
        only the columns).
    """
    cfg = config or StructuredLightConfig()
    if "phase_0" not in images:
        col, row = decode_gray_code(images, cfg)
        return ProjectorCodes(col, row, np.full(col.shape, np.nan))
    # the phase gives the column within a fringe: the Gray code need only say which fringe,
    # so its column bits finer than a quarter period (which a camera coarser than the
    # projector cannot read) are left out
    p = cfg.phase_period_px
    skip = max(0, int(np.floor(np.log2(p / 4.0))))
    col, row = decode_gray_code(images, cfg, coarse_col_bits=skip)  # rows: every bit
    phase, modulation = decode_phase(images)
    u_phase = p * phase / (2 * np.pi)
    with np.errstate(invalid="ignore"):
        k = np.round((col - u_phase) / p)
        fine = k * p + u_phase
        fine[(modulation < cfg.min_modulation)
             | (np.abs(fine - col) > 2.0**skip / 2.0 + 1.0)] = np.nan
    return ProjectorCodes(fine, np.where(np.isfinite(fine), row, np.nan), modulation)


def depth_from_projector(codes: ProjectorCodes, camera: PinholeCamera,
                         projector: PinholeCamera, T_cam_projector: NDArray[np.float64]
                         ) -> SurfaceEstimate:
    """Camera-projector triangulation: each pixel's ray against its projector column's plane.

    Args:
        codes: Decoded projector columns of the camera's pixels.
        camera: The camera.
        projector: The projector as a pinhole (no distortion).
        T_cam_projector: (4, 4) projector pose in the camera frame.

    Returns:
        The surface (method ``sl``), confidence from the modulation.
    """
    R, t = T_cam_projector[:3, :3], T_cam_projector[:3, 3]
    fx, cx = projector.K[0, 0], projector.K[0, 2]
    u = codes.column
    # the column's plane in the projector frame: fx X + (cx - u) Z = 0
    n_p = np.stack([np.full(u.shape, fx), np.zeros(u.shape), cx - u], axis=-1)
    n_c = n_p @ R.T
    rays = camera.pixel_rays()
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (n_c @ t) / np.einsum("hwk,hwk->hw", n_c, rays)
    depth = np.where(np.isfinite(z) & (z > 0), z, 0.0).astype(np.float32)
    return SurfaceEstimate(depth, camera, "sl", _confidence(codes))


def _confidence(codes: ProjectorCodes) -> NDArray[np.float32] | None:
    m = codes.modulation
    if not np.any(np.isfinite(m)):
        return None
    return np.clip(np.nan_to_num(m) / 255.0, 0, 1).astype(np.float32)


def depth_from_stereo_codes(left: ProjectorCodes, right: ProjectorCodes, rig: StereoRig,
                            grid: RectifiedGrid | None = None) -> SurfaceEstimate:
    """Camera-camera triangulation of pixels lit by the same projector point.

    The projector needs no calibration. Both code maps are rectified; along each rectified
    row the right image's sub-pixel projector column is monotonic in x, so the right position
    of every left pixel's column is found by interpolation (a disparity), kept where the
    projector rows agree, and lifted to the left camera.

    Args:
        left: Codes of the left image.
        right: Codes of the right image.
        rig: The stereo calibration.
        grid: The rig's rectification (computed when not given).

    Returns:
        The surface in the left camera (method ``sl``).
    """
    grid = grid or RectifiedGrid(rig)
    rect = grid.rect
    # columns are continuous: bilinear (NaN neighbours give NaN); rows are labels: nearest
    col_l = cv2.remap(left.column.astype(np.float32), *rect.map_left, cv2.INTER_LINEAR,
                      borderValue=float("nan"))
    col_r = cv2.remap(right.column.astype(np.float32), *rect.map_right, cv2.INTER_LINEAR,
                      borderValue=float("nan"))
    row_l = cv2.remap(left.row.astype(np.float32), *rect.map_left, cv2.INTER_NEAREST,
                      borderValue=float("nan"))
    row_r = cv2.remap(right.row.astype(np.float32), *rect.map_right, cv2.INTER_NEAREST,
                      borderValue=float("nan"))
    h, w = col_l.shape
    disp = np.full((h, w), np.nan, np.float32)
    xs = np.arange(w, dtype=np.float64)
    for y in range(h):
        ok_r = np.isfinite(col_r[y])
        ok_l = np.isfinite(col_l[y])
        if ok_r.sum() < 2 or not ok_l.any():
            continue
        xr, cr = xs[ok_r], col_r[y, ok_r].astype(np.float64)
        if cr[-1] < cr[0]:
            xr, cr = xr[::-1], cr[::-1]
        mono = np.concatenate([[True], np.diff(cr) > 0])  # keep the increasing run only
        xr, cr = xr[mono], cr[mono]
        if len(cr) < 2:
            continue
        xl = xs[ok_l]
        target = col_l[y, ok_l].astype(np.float64)
        inside = (target >= cr[0]) & (target <= cr[-1])
        x_match = np.interp(target[inside], cr, xr)
        j = np.clip(np.round(x_match).astype(np.intp), 0, w - 1)
        same_row = np.abs(row_r[y, j] - row_l[y, xl[inside].astype(np.intp)]) <= 1.0
        # a gap in the right code (an occlusion) must not be bridged: the two right samples
        # around the match must be neighbouring pixels
        k = np.clip(np.searchsorted(cr, target[inside]), 1, len(cr) - 1)
        keep = same_row & (np.abs(xr[k] - xr[k - 1]) <= 2.0)
        disp[y, xl[inside].astype(np.intp)[keep]] = (xl[inside] - x_match)[keep]
    depth = grid.left_depth(disp)
    return SurfaceEstimate(depth, rig.left, "sl", _confidence(left))
