"""Camera/probe set-ups for the tracking study.

The probe sits at a distance and orientation in the camera frame, with the tissue phantom a
fixed distance behind it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.se3 import look_at, make_transform, rotation_y, rotation_z
from radioguide.sim.render import FramePose
from radioguide.sim.scene import Scene

__all__ = ["camera_frame_pose", "pose_in_view"]

# Probe orientation at roll = pitch = yaw = 0: axis along the image's +x, seam towards the lens.
_R0 = np.column_stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def camera_frame_pose(distance_mm: float, roll: float = 0.0, pitch: float = 0.0,
                      yaw: float = 0.0, marker_centre_mm: float = 16.0,
                      offset: tuple[float, float] = (0.0, 0.0)) -> NDArray[np.float64]:
    """``T_cam_probe`` with the marker's centre on the optical axis at ``distance_mm``.

    Args:
        distance_mm: Depth of the marker's centre, mm.
        roll: Rotation about the probe's own axis, radians.
        pitch: Rotation about the optical axis (in the image plane), radians.
        yaw: Rotation about the camera's y axis (90 degrees points the probe along the
            optical axis: end-on), radians.
        marker_centre_mm: Distance of the marker's centre behind the front face, mm.
        offset: Lateral (x, y) offset of the marker centre in the camera frame, mm.

    Returns:
        (4, 4) ``T_cam_probe``.
    """
    R = rotation_y(yaw) @ rotation_z(pitch) @ _R0 @ rotation_z(roll)
    centre_cam = np.array([offset[0], offset[1], distance_mm])
    return make_transform(R, centre_cam - R @ np.array([0.0, 0.0, -marker_centre_mm]))


def pose_in_view(scene: Scene, T_cam_probe: NDArray[np.float64], background_mm: float = 35.0
                 ) -> FramePose:
    """A frame pose with the probe at ``T_cam_probe`` and the tissue behind it.

    The camera looks straight down at the phantom's centre from ``background_mm`` beyond the
    probe's depth.
    """
    x0, x1, y0, y1 = scene.surface.extent_mm
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    hc = float(scene.surface.height(cx, cy))
    depth = float(T_cam_probe[2, 3]) + background_mm
    T_tissue_cam = look_at([cx, cy, hc + depth], [cx, cy, hc], [0.0, 1.0, 0.0])
    return FramePose(T_tissue_cam=T_tissue_cam, T_tissue_probe=T_tissue_cam @ T_cam_probe)
