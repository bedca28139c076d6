"""Motion blur taken off an image region: a line blur found in the cepstrum, then Richardson-Lucy.

A probe that moves during the exposure leaves a streak: the sharp image convolved with a line
``L`` px long at angle ``theta`` (uniform motion over the exposure). The line's spectrum,
``sinc(pi L u.d)``, has zeros every ``1 / L`` along the motion ``d``, so the log spectrum of the
blurred image carries a periodic ripple and its cepstrum (the inverse transform of the log
magnitude) a sharp negative peak at ``+-L d``; the image's own structure spreads over the
cepstrum's centre. M. Cannon, "Blind deconvolution of spatially invariant image blurs with
phase", IEEE Trans. ASSP 24(1), 1976; R. Rom, "On the cepstrum of two-dimensional functions",
IEEE Trans. IT 21(2), 1975. With the line known, the region is restored in linear light by
Richardson-Lucy iterations (:func:`richardson_lucy_streak`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.utils.srgb import linear_to_srgb_u8, srgb_to_linear

__all__ = ["LineBlur", "deblur_region", "estimate_line_blur", "line_kernel",
           "richardson_lucy_streak"]


@dataclass(frozen=True)
class LineBlur:
    """A streak: uniform motion over the exposure.

    Attributes:
        length_px: The streak's length, px.
        angle_rad: Its direction in the image, radians in [0, pi) from +x towards +y.
        depth: How far the cepstral peak stands below the cepstrum around it, in robust standard
            deviations (a sharp image's deepest value is a few; a streak's tens).
    """

    length_px: float
    angle_rad: float
    depth: float


def line_kernel(length_px: float, angle_rad: float) -> NDArray[np.float32]:
    """A normalised streak kernel ``length_px`` long, centred: points along it, splatted bilinearly.

    Args:
        length_px: Length, px.
        angle_rad: Direction, radians from +x towards +y.

    Returns:
        (2n + 1, 2n + 1) float32 kernel summing to 1, ``n = ceil(length / 2) + 1``.
    """
    n = int(math.ceil(length_px / 2)) + 1
    k = np.zeros((2 * n + 1, 2 * n + 1), np.float32)
    t = np.linspace(-0.5, 0.5, max(2, int(math.ceil(4 * length_px)) + 1))
    x, y = n + length_px * t * math.cos(angle_rad), n + length_px * t * math.sin(angle_rad)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    for dx, dy, wgt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                        (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(k, (y0 + dy, x0 + dx), wgt.astype(np.float32))
    return k / max(float(k.sum()), 1e-9)


def _spectrum(image: NDArray[np.float32]) -> NDArray[np.float32]:
    """(H, W, 2) DFT of a single-channel float32 image."""
    return cv2.dft(np.ascontiguousarray(image, np.float32), flags=cv2.DFT_COMPLEX_OUTPUT)


def _parabola_offset(lo: float, mid: float, hi: float) -> float:
    """Sub-sample offset of a parabola's extremum through three samples, in [-0.5, 0.5]."""
    den = lo - 2.0 * mid + hi
    return float(np.clip(0.5 * (lo - hi) / den, -0.5, 0.5)) if den != 0 else 0.0


def estimate_line_blur(gray: NDArray, min_length_px: float = 3.0,
                       max_length_px: float | None = None) -> LineBlur | None:
    """The streak in an image region, from the deepest negative peak of its cepstrum.

    Args:
        gray: (H, W) region, best in linear light (any numeric type); at least 16 px a side.
        min_length_px: Shortest streak looked for (shorter ones sit in the cepstrum's centre).
        max_length_px: Longest; default a third of the region's smaller side.

    Returns:
        The streak, or None when the region is too small or flat.
    """
    img = np.asarray(gray, np.float32)
    h, w = img.shape[:2]
    longest = min(h, w) / 3.0 if max_length_px is None else max_length_px
    if min(h, w) < 16 or longest <= min_length_px or float(img.std()) <= 1e-6:
        return None
    window = cv2.createHanningWindow((w, h), cv2.CV_32F)
    spec = _spectrum((img - float(img.mean())) * window)
    mag = cv2.magnitude(spec[..., 0], spec[..., 1])
    log_mag = np.log(mag + 1e-3 * float(mag.max()) + 1e-12).astype(np.float32)
    # the log magnitude of a real image's spectrum is even, so its forward and inverse
    # transforms agree: the real part of the forward one, scaled
    cep = np.fft.fftshift(_spectrum(log_mag)[..., 0] / float(h * w))
    cy, cx = h // 2, w // 2
    yy, xx = np.mgrid[:h, :w]
    radius = np.hypot(yy - cy, xx - cx)
    annulus = (radius >= min_length_px) & (radius <= longest)
    values = cep[annulus]
    i = int(np.argmin(np.where(annulus, cep, np.inf)))
    y, x = divmod(i, w)
    if not (0 < y < h - 1 and 0 < x < w - 1):
        return None
    median = float(np.median(values))
    spread = 1.4826 * float(np.median(np.abs(values - median))) + 1e-12
    dx = x - cx + _parabola_offset(cep[y, x - 1], cep[y, x], cep[y, x + 1])
    dy = y - cy + _parabola_offset(cep[y - 1, x], cep[y, x], cep[y + 1, x])
    return LineBlur(length_px=math.hypot(dx, dy), angle_rad=math.atan2(dy, dx) % math.pi,
                    depth=(median - float(cep[y, x])) / spread)


def richardson_lucy_streak(image: NDArray[np.float32], blur: LineBlur, iterations: int = 20
                           ) -> NDArray[np.float32]:
    """Restore a streaked image by Richardson-Lucy iterations.

    W. Richardson, JOSA 62(1), 1972; L. Lucy, AJ 79, 1974: ``x <- x K^T(y / K x)``, which keeps
    the image positive and rings less than a linear inverse filter at the streak's spectral
    zeros. The image is first turned so that the streak runs along the rows, where the blur
    and its adjoint are one-dimensional filters (a 20-step restoration of a 300 x 550 region
    takes tens of milliseconds).

    Args:
        image: (H, W) or (H, W, C) float32, linear light in [0, 1].
        blur: The streak.
        iterations: Richardson-Lucy steps.

    Returns:
        float32 array shaped like ``image``.
    """
    img = np.asarray(image, np.float32)
    planes = img[..., None] if img.ndim == 2 else img
    h, w = planes.shape[:2]
    c, s = abs(math.cos(blur.angle_rad)), abs(math.sin(blur.angle_rad))
    pad = int(math.ceil(blur.length_px)) + 2
    size = (int(math.ceil(w * c + h * s)) + 2 * pad, int(math.ceil(w * s + h * c)) + 2 * pad)
    turn = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), math.degrees(blur.angle_rad),
                                   1.0)
    turn[:, 2] += [(size[0] - w) / 2.0, (size[1] - h) / 2.0]
    along = line_kernel(blur.length_px, 0.0)
    row = along[along.shape[0] // 2][None]  # the streak along +x lies on the middle row
    flipped = row[:, ::-1].copy()
    out = np.empty_like(planes)
    for ch in range(planes.shape[2]):
        seen = cv2.warpAffine(np.ascontiguousarray(planes[..., ch]), turn, size,
                              flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        seen = np.maximum(seen, 1e-4)
        sharp = seen.copy()
        for _ in range(iterations):
            predicted = cv2.filter2D(sharp, -1, row, borderType=cv2.BORDER_REFLECT)
            sharp *= cv2.filter2D(seen / np.maximum(predicted, 1e-4), -1, flipped,
                                  borderType=cv2.BORDER_REFLECT)
        out[..., ch] = cv2.warpAffine(sharp, turn, (w, h),
                                      flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
                                      borderMode=cv2.BORDER_REFLECT)
    return out[..., 0] if img.ndim == 2 else out


def deblur_region(rgb: NDArray[np.uint8], box: tuple[int, int, int, int], blur: LineBlur,
                  iterations: int = 20) -> NDArray[np.uint8]:
    """A copy of the image with one region restored from a streak.

    The restoration is in linear light, with sRGB taken as the camera's coding.

    Args:
        rgb: (H, W, 3) uint8 sRGB image (not modified).
        box: ``(x0, y0, x1, y1)`` region, px (clipped to the image).
        blur: The streak over the region.
        iterations: Richardson-Lucy steps.

    Returns:
        (H, W, 3) uint8: the image, the region restored.
    """
    h, w = rgb.shape[:2]
    x0, y0 = max(0, int(box[0])), max(0, int(box[1]))
    x1, y1 = min(w, int(box[2])), min(h, int(box[3]))
    out = rgb.copy()
    if x1 - x0 < 2 or y1 - y0 < 2:
        return out
    restored = richardson_lucy_streak(srgb_to_linear(rgb[y0:y1, x0:x1]), blur, iterations)
    out[y0:y1, x0:x1] = linear_to_srgb_u8(restored)
    return out
