"""Surgical smoke taken off an image: the dark channel prior.

K. He, J. Sun, X. Tang, "Single image haze removal using dark channel prior", CVPR 2009 (TPAMI
33(12), 2011). In a clear image most patches hold a pixel dark in some channel; the tissue's
blue and green are low. Smoke adds a veil of airlight ``A`` over the view, weighted by
``1 - t``: ``I = J t + A (1 - t)``. ``A`` is taken grey, from the brightest of the most veiled
pixels. The patch minimum of ``I / A`` over the channels estimates ``1 - t``; the
transmission is refined with a guided filter (K. He, J. Sun, X. Tang, "Guided image
filtering", ECCV 2010; OpenCV's ``ximgproc``) and the scene is recovered as
``J = (I - A) / max(t, t_min) + A``.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["dark_channel", "dehaze"]


def dark_channel(image: NDArray[np.float32], patch: int = 15) -> NDArray[np.float32]:
    """The minimum over the channels and over a ``patch`` x ``patch`` window.

    Args:
        image: (H, W, 3) float32 image.
        patch: Window side, pixels.

    Returns:
        (H, W) float32.
    """
    lowest = np.minimum(np.minimum(image[..., 0], image[..., 1]), image[..., 2])
    return cv2.erode(lowest, np.ones((patch, patch), np.uint8))


def dehaze(rgb: NDArray[np.uint8], omega: float = 0.9, t_min: float = 0.2, patch: int = 15
           ) -> NDArray[np.uint8]:
    """The image with the smoke's veil removed.

    Args:
        rgb: (H, W, 3) uint8 image.
        omega: Share of the veil removed (below 1 keeps a little, as aerial perspective).
        t_min: Smallest transmission (bounds the gain where the veil is thickest).
        patch: Dark-channel window, pixels.

    Returns:
        (H, W, 3) uint8, the same size.
    """
    image = rgb.astype(np.float32) / 255.0
    dark = dark_channel(image, patch)
    # the airlight: the brightest of the 0.1 % most veiled pixels, as grey (smoke scatters
    # the white light; a per-channel estimate would tint the recovered scene)
    veiled = np.argsort(dark.ravel())[-max(1, dark.size // 1000):]
    airlight = max(float(image.reshape(-1, 3)[veiled].mean(axis=1).max()), 1e-3)
    transmission = 1.0 - omega * dark_channel(image / airlight, patch)
    transmission = cv2.ximgproc.guidedFilter(image, transmission.astype(np.float32), 2 * patch,
                                             1e-3)
    recovered = (image - airlight) / np.maximum(transmission, t_min)[..., None] + airlight
    return (np.clip(recovered, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
