"""The plug-in point for depth networks (SADepth, M3Depth, SDSNet come later).

Any object with ``predict(left, right=None) -> depth`` (z in mm on the left image's grid, or
in arbitrary units for a monocular network) becomes a surface source through
:func:`learned_surface`. A monocular prediction has no scale: it is fixed by the median ratio
to a reference surface (e.g. sparse SfM points or stereo), as in monocular depth evaluation
(C. Godard et al., "Digging into self-supervised monocular depth estimation", ICCV 2019).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["DepthPredictor", "learned_surface", "median_scale"]


@runtime_checkable
class DepthPredictor(Protocol):
    """A depth network wrapped for radioguide."""

    def predict(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None = None
                ) -> NDArray[np.floating]:
        """(H, W) depth of the left image (mm, or relative for a monocular network)."""
        ...


def median_scale(depth: NDArray[np.floating], reference: SurfaceEstimate) -> float:
    """The factor that brings a relative depth map to the reference's scale (median ratio).

    Raises:
        DataError: If the two share no valid pixel.
    """
    d = np.asarray(depth, dtype=np.float64)
    both = reference.valid & np.isfinite(d) & (d > 0)
    if not both.any():
        raise DataError("the prediction and the reference surface share no valid pixel")
    return float(np.median(reference.depth[both] / d[both]))


def learned_surface(predictor: DepthPredictor, left: NDArray[np.uint8], camera: PinholeCamera,
                    right: NDArray[np.uint8] | None = None,
                    scale_reference: SurfaceEstimate | None = None) -> SurfaceEstimate:
    """Run a depth network and wrap its output as a surface.

    Args:
        predictor: The network.
        left: (H, W, 3) RGB left image.
        camera: The left camera (its grid must match the prediction).
        right: Optional right image for stereo networks.
        scale_reference: Scale a relative (monocular) prediction to this surface.

    Returns:
        The surface (method ``learned``).

    Raises:
        DataError: If the prediction's size differs from the camera's.
    """
    depth = np.asarray(predictor.predict(left, right), dtype=np.float64)
    if depth.shape != (camera.height, camera.width):
        raise DataError(f"the depth network returned {depth.shape[1]} x {depth.shape[0]} px "
                        f"for a {camera.width} x {camera.height} camera")
    if scale_reference is not None:
        depth = depth * median_scale(depth, scale_reference)
    return SurfaceEstimate(depth.astype(np.float32), camera, "learned")
