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

__all__ = ["camera_frame_pose", "pose_in_view", "wobble_poses"]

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


def wobble_poses(n: int, wobble_deg: float, rng: np.random.Generator, distance_mm: float = 100.0,
                 fixed_tip: bool = False) -> list[NDArray[np.float64]]:
    """A probe rolling by ``wobble_deg`` and yawing by half that, over one period of n frames.

    Args:
        n: Number of poses.
        wobble_deg: Roll amplitude, degrees (the yaw amplitude is half of it).
        rng: Draws the starting roll and the pitch.
        distance_mm: Depth of the marker's centre in the first pose, mm.
        fixed_tip: Pivot about the first pose's tip (the thesis's projection-error protocol)
            instead of about the marker's centre.

    Returns:
        n (4, 4) ``T_cam_probe``.
    """
    roll0, pitch0 = rng.uniform(0, 2 * np.pi), rng.uniform(-0.5, 0.5)
    poses: list[NDArray[np.float64]] = []
    for k in range(n):
        phase = 2 * np.pi * k / max(n - 1, 1)
        T = camera_frame_pose(distance_mm, roll=roll0 + np.deg2rad(wobble_deg) * np.sin(phase),
                              pitch=pitch0, yaw=np.deg2rad(wobble_deg / 2) * np.cos(phase))
        if fixed_tip and poses:
            T[:3, 3] = poses[0][:3, 3]
        poses.append(T)
    return poses
