"""Light the phantom's renderer does not model: cast shadows and dark tissue beside the probe.

The renderer lights the scene from the lens itself, so the probe hides its own shadow. A real
laparoscope's light leaves the tip beside the lens (a ring of fibres, or a separate port) and
the tissue around an instrument is often dark: a fold or a cavity the light does not reach,
or blood. Both put dark pixels next to the probe, where a segmenter that takes dark pixels
for the probe leaks (issue 23: on a real Coffbee frame the dark-probe mask took a dark
background region with it).

- :func:`shadow`: the probe's, cable's and grasper's shadow on the tissue from a point light
  ``4 + 8 s`` mm beside the lens (a random direction), the shadowed tissue keeping
  ``1 - (0.4 + 0.5 s)`` of its light, with a soft edge.
- :func:`dark_surround`: the tissue on one side of the probe body, from its silhouette out to
  ``(0.5 + 1.5 s)`` of the body's width in the image, darkened to ``0.25 - 0.17 s`` of its
  light and fading out over the outer third.

Both take linear float32 images (``radioguide.sim.degrade_ops``) and are seeded by the caller.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.sim import kernels
from radioguide.sim.probe import ProbeModel

__all__ = ["dark_surround", "shadow"]

Image = NDArray[np.float32]


def _tissue_points(depth: NDArray[np.float32], part: NDArray[np.uint8], camera: PinholeCamera
                   ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """The tissue pixels and their (k, 3) camera-frame points, mm."""
    tissue = (part == kernels.PART_TISSUE) & (depth > 0)
    vs, us = np.nonzero(tissue)
    rays = cv2.undistortPoints(np.column_stack([us, vs]).reshape(-1, 1, 2).astype(np.float64),
                               camera.K, camera.dist).reshape(-1, 2)
    z = depth[vs, us].astype(np.float64)
    return tissue, np.column_stack([rays * z[:, None], z])


def _blocked(points: NDArray[np.float64], light: NDArray[np.float64],
             cylinder: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether each segment from a point to the light crosses one capped cylinder.

    Args:
        points: (k, 3) points, in the frame the cylinder record is in.
        light: (3,) the light.
        cylinder: One record of :meth:`ProbeModel.cylinders` (its rotation, centre, radius and
            z-range in its own frame).
    """
    R = cylinder[0:9].reshape(3, 3)
    centre = cylinder[9:12]
    radius, z0, z1 = cylinder[12:15]
    p = (points - centre) @ R.T
    d = (light - centre) @ R.T - p
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2.0 * (p[:, 0] * d[:, 0] + p[:, 1] * d[:, 1])
    c = p[:, 0] ** 2 + p[:, 1] ** 2 - radius ** 2
    disc = b ** 2 - 4.0 * a * c
    ok = (disc >= 0) & (a > 1e-12)
    root = np.sqrt(np.where(ok, disc, 0.0))
    safe = np.where(a > 1e-12, a, 1.0)
    t_in = np.maximum((-b - root) / (2.0 * safe), 0.0)
    t_out = np.minimum((-b + root) / (2.0 * safe), 1.0)
    # where z lies in [z0, z1] along the segment
    dz = np.where(np.abs(d[:, 2]) > 1e-12, d[:, 2], 1e-12)
    ta, tb = (z0 - p[:, 2]) / dz, (z1 - p[:, 2]) / dz
    lo = np.maximum(t_in, np.minimum(ta, tb))
    hi = np.minimum(t_out, np.maximum(ta, tb))
    return ok & (lo < hi) & (hi > 1e-6)


def shadow(image: Image, depth: NDArray[np.float32], part: NDArray[np.uint8],
           camera: PinholeCamera, T_cam_probe: NDArray[np.float64], probe: ProbeModel,
           s: float, rng: np.random.Generator) -> Image:
    """The instruments' shadow on the tissue from a light beside the lens (module docstring)."""
    tissue, points = _tissue_points(depth, part, camera)
    if not len(points):
        return image
    angle = rng.uniform(0.0, 2.0 * math.pi)
    offset = 4.0 + 8.0 * s
    light = np.array([offset * math.cos(angle), offset * math.sin(angle), 0.0])
    dark = np.zeros(len(points), bool)
    for cylinder in probe.cylinders(T_cam_probe):
        dark |= _blocked(points, light, cylinder)
    mask = np.zeros(part.shape, np.float32)
    mask[tissue] = dark
    mask = cv2.GaussianBlur(mask, (0, 0), 1.5) * tissue
    keep = 1.0 - (0.4 + 0.5 * s) * mask
    return (image * keep[..., None]).astype(np.float32)


def dark_surround(image: Image, part: NDArray[np.uint8], camera: PinholeCamera,
                  T_cam_probe: NDArray[np.float64], probe: ProbeModel, s: float,
                  rng: np.random.Generator) -> Image:
    """Dark tissue along one side of the probe body (module docstring)."""
    body = (part == kernels.PART_PROBE_BODY) | (part == kernels.PART_PROBE_FACE)
    if not body.any():
        return image
    ends = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -probe.length_mm]])
    ends = ends @ T_cam_probe[:3, :3].T + T_cam_probe[:3, 3]
    px = cv2.projectPoints(ends, np.zeros(3), np.zeros(3), camera.K, camera.dist)[0].reshape(2, 2)
    along = px[1] - px[0]
    if np.linalg.norm(along) < 1e-6:
        along = np.array([1.0, 0.0])
    normal = np.array([-along[1], along[0]]) / np.linalg.norm(along)
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    bordered = cv2.copyMakeBorder(body.astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    width = 2.0 * float(cv2.distanceTransform(bordered, cv2.DIST_L2, 5).max())
    reach = max(2.0, (0.5 + 1.5 * s) * width)
    away = cv2.distanceTransform((~body).astype(np.uint8), cv2.DIST_L2, 5)
    h, w = part.shape
    yy, xx = np.mgrid[0:h, 0:w]
    beside = side * ((xx - px[0, 0]) * normal[0] + (yy - px[0, 1]) * normal[1]) > 0
    fade = np.clip((reach - away) / (reach / 3.0), 0.0, 1.0)
    weight = np.where(beside & (part == kernels.PART_TISSUE), fade, 0.0).astype(np.float32)
    weight = cv2.GaussianBlur(weight, (0, 0), 1.0) * (part == kernels.PART_TISSUE)
    keep = 1.0 - (1.0 - (0.25 - 0.17 * s)) * weight
    return (image * keep[..., None]).astype(np.float32)
