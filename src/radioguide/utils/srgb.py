"""8-bit sRGB and linear light (IEC 61966-2-1).

Blur, light fall-off and deconvolution act on linear light; cameras and files hold sRGB codes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["linear_to_srgb_u8", "srgb_to_linear"]


def srgb_to_linear(image_u8: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Convert an 8-bit sRGB image to linear light in [0, 1] (IEC 61966-2-1).

    Args:
        image_u8: uint8 array of any shape.

    Returns:
        float32 array of the same shape.
    """
    x = image_u8.astype(np.float32) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb_u8(linear: NDArray) -> NDArray[np.uint8]:
    """Encode linear light in [0, 1] as 8-bit sRGB (IEC 61966-2-1), clipped.

    Args:
        linear: Float array of any shape.

    Returns:
        uint8 array of the same shape.
    """
    x = np.clip(linear, 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1.0 / 2.4) - 0.055)
    return np.floor(y * 255.0 + 0.5).astype(np.uint8)
