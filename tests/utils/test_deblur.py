"""The streak's cepstral estimate and its Richardson-Lucy removal, against known streaks.

The blurred images are made without ``line_kernel``: as the mean of the sharp image shifted
along the streak (``cv2.warpAffine``, sub-pixel), which is what a uniform motion over the
exposure integrates.
"""

import math

import cv2
import numpy as np
import pytest

from radioguide.utils.deblur import (
    LineBlur,
    deblur_region,
    estimate_line_blur,
    line_kernel,
    richardson_lucy_streak,
)
from radioguide.utils.srgb import linear_to_srgb_u8, srgb_to_linear


def _scene(seed=0, shape=(200, 240)):
    """Sharp, linear-light blobs and edges: dark dots and squares on white, over mid grey."""
    rng = np.random.default_rng(seed)
    img = np.full(shape, 0.35, np.float32)
    img[30:170, 30:210] = 0.9
    for _ in range(40):
        y, x = rng.integers(40, 160), rng.integers(40, 200)
        if rng.random() < 0.5:
            cv2.circle(img, (int(x), int(y)), int(rng.integers(3, 7)), 0.03, -1)
        else:
            s = int(rng.integers(5, 12))
            img[y:y + s, x:x + s] = 0.03
    return img


def _streak(img, length, angle, samples=64):
    """The mean of the image shifted along the streak, ``length`` px at ``angle``."""
    out = np.zeros_like(img)
    for t in np.linspace(-0.5, 0.5, samples):
        shift = np.float32([[1, 0, length * t * math.cos(angle)],
                            [0, 1, length * t * math.sin(angle)]])
        out += cv2.warpAffine(img, shift, img.shape[::-1], flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REFLECT)
    return out / samples


def test_line_kernel_is_a_centred_streak_of_its_length():
    for length, angle in ((9.0, 0.3), (15.5, 2.0), (4.0, 0.0)):
        k = line_kernel(length, angle).astype(np.float64)
        assert k.sum() == pytest.approx(1.0, abs=1e-6)
        n = (k.shape[0] - 1) / 2
        ys, xs = np.mgrid[:k.shape[0], :k.shape[1]] - n
        assert abs((k * xs).sum()) < 1e-6 and abs((k * ys).sum()) < 1e-6
        along = xs * math.cos(angle) + ys * math.sin(angle)
        across = -xs * math.sin(angle) + ys * math.cos(angle)
        # a uniform segment of length L has variance L^2 / 12; the bilinear splats add ~1/6 px^2
        # and the sampled end points a few per cent
        var = (k * along ** 2).sum()
        assert abs(var - (length ** 2 / 12 + 1 / 6)) < 0.08 * length ** 2 / 12 + 0.15, var
        assert (k * across ** 2).sum() < 0.2


@pytest.mark.parametrize("length, angle", [(7.0, 0.4), (12.0, 1.9), (20.0, 2.8), (9.5, 1.5708)])
def test_the_cepstrum_finds_the_streak(length, angle):
    blurred = _streak(_scene(1), length, angle)
    found = estimate_line_blur(blurred)
    assert found is not None
    assert found.length_px == pytest.approx(length, abs=0.8)
    turn = abs(found.angle_rad - angle) % math.pi
    assert min(turn, math.pi - turn) < math.radians(4)
    # the streak stands far deeper in the cepstrum than anything in the sharp image
    sharp = estimate_line_blur(_scene(1))
    assert sharp is not None and found.depth > 2 * sharp.depth


def test_flat_or_tiny_regions_give_no_streak():
    assert estimate_line_blur(np.full((64, 64), 0.5, np.float32)) is None
    assert estimate_line_blur(np.random.default_rng(0).random((10, 40))) is None


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


@pytest.mark.parametrize("seed, length, angle", [(2, 14.0, 0.7), (4, 8.0, 2.0), (5, 20.0, 1.2)])
def test_richardson_lucy_restores_a_streaked_region(seed, length, angle):
    sharp = _scene(seed)
    streaked = _streak(sharp, length, angle)
    inner = (slice(30, 170), slice(30, 210))
    before = _rms((streaked - sharp)[inner])
    after = _rms((richardson_lucy_streak(streaked, LineBlur(length, angle, 0.0)) - sharp)[inner])
    # measured 20-29 % less error in 20 steps (the restoration converges slowly on a box)
    assert after < 0.85 * before, (before, after)
    # undoing the wrong streak (across the true one) makes it worse, not better
    wrong = richardson_lucy_streak(streaked, LineBlur(length, angle + math.pi / 2, 0.0))
    assert _rms((wrong - sharp)[inner]) > before


def test_deblur_region_restores_only_its_box_and_leaves_the_input():
    sharp = _scene(3)
    blur = LineBlur(10.0, 2.2, 0.0)
    rgb = linear_to_srgb_u8(np.dstack([_streak(sharp, blur.length_px, blur.angle_rad)] * 3))
    before = rgb.copy()
    out = deblur_region(rgb, (20, 20, 220, 180), blur)
    assert np.array_equal(rgb, before)
    assert np.array_equal(out[:20], rgb[:20]) and np.array_equal(out[:, 220:], rgb[:, 220:])
    inner = (slice(40, 160), slice(40, 200))
    err_before = _rms((srgb_to_linear(rgb)[..., 0] - sharp)[inner])
    err_after = _rms((srgb_to_linear(out)[..., 0] - sharp)[inner])
    assert err_after < 0.85 * err_before, (err_before, err_after)
