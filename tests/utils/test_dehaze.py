"""The dark-channel dehaze against a veil put on a known image."""

import cv2
import numpy as np

from radioguide.utils.dehaze import dark_channel, dehaze


def _tissue(seed=0):
    """A clear 256 x 320 image: red tissue with texture, specular highlights (the airlight's
    estimate needs bright pixels, as real views have) and a dark instrument band."""
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur(rng.normal(0, 1, (256, 320)).astype(np.float32), (0, 0), 4)
    image = np.stack([0.65 + 0.1 * texture, 0.25 + 0.05 * texture, 0.22 + 0.05 * texture], 2)
    image[100:140, 60:260] = 0.12  # the probe
    for y, x in rng.integers(20, 236, (6, 2)):
        cv2.circle(image, (int(x), int(y)), 6, (1.0, 1.0, 1.0), -1)
    return np.clip(image, 0, 1).astype(np.float32)


def test_a_uniform_veil_comes_off():
    clear = _tissue()
    airlight, t = np.array([0.85, 0.85, 0.85], np.float32), 0.55
    veiled = clear * t + airlight * (1 - t)
    rgb = (veiled * 255 + 0.5).astype(np.uint8)
    out = dehaze(rgb).astype(np.float32) / 255
    before = np.abs(veiled - clear).mean()
    after = np.abs(out - clear).mean()
    assert after < 0.65 * before, (before, after)  # measured: 0.224 -> 0.125
    # the probe is dark again: the dark-probe threshold (value 90 / 255) holds once more
    assert veiled[120, 160].max() > 90 / 255 > out[120, 160].max()

    def redness(im):
        return ((im[..., 0] - im[..., 1]) / np.maximum(im.max(axis=2), 1e-3))[10:90].mean()

    # the tissue is red again (the probe's region is told apart by it): 0.30 -> 0.70, clear 0.61
    assert redness(veiled) < 0.6 * redness(clear) < 0.8 * redness(clear) < redness(out)


def test_dark_channel_is_the_patch_minimum():
    image = np.ones((40, 50, 3), np.float32)
    image[20, 25, 1] = 0.1
    dark = dark_channel(image, patch=5)
    assert dark.shape == (40, 50)
    assert np.allclose(dark[18:23, 23:28], 0.1) and dark[17, 25] == 1.0 and dark[20, 22] == 1.0
