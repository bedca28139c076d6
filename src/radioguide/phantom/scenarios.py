"""Camera/probe set-ups for the tracking study.

The probe sits at a distance and orientation in the camera frame, with the tissue phantom a
fixed distance behind it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import apply_transform, look_at, make_transform, rotation_y, rotation_z
from radioguide.marker.design import MarkerDesign
from radioguide.sim import kernels
from radioguide.sim.render import FramePose, RenderedFrame
from radioguide.sim.scene import Scene

__all__ = ["camera_frame_pose", "marker_in_view", "pose_in_view", "probe_from_border",
           "probe_outside_share", "wobble_poses"]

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



def marker_in_view(design: MarkerDesign, frame: RenderedFrame, camera: PinholeCamera,
                   lines: int = 2, per_line: int = 4,
                   hidden: NDArray[np.bool_] | None = None) -> bool:
    """Whether enough of the marker shows for a pose: ``lines`` lines of ``per_line`` features.

    A line feature shows when it projects inside the image (3 px from its edge), faces the
    camera within 70 degrees and is what the render shows at its pixel (the probe's body at its
    depth: not hidden by the grasper or the probe itself). Issue 23 asks for views down to two
    lines of four features; a random pose often leaves the probe mostly outside the image, or
    turned so that its lines face away.

    Args:
        design: The marker.
        frame: The clean render (its truth, depth and part maps).
        camera: The camera it was rendered for.
        lines: Lines needed.
        per_line: Features each of them needs.
        hidden: (H, W) pixels something laid over the strip hides (the grasper's jaws, blood:
            :meth:`radioguide.sim.degrade.Degrader.apply_covered`); a feature there does not
            show. None: nothing over it.
    """
    T = frame.truth.T_cam_probe
    feats = [f for f in design.features() if f.line >= 0]
    xyz = np.array([f.xyz for f in feats]) @ T[:3, :3].T + T[:3, 3]
    normal = np.array([[math.cos(design.line_angle(f.line)), math.sin(design.line_angle(f.line)),
                        0.0] for f in feats]) @ T[:3, :3].T
    facing = np.einsum("nk,nk->n", normal, -xyz / np.linalg.norm(xyz, axis=1, keepdims=True))
    px = camera.project(xyz)
    h, w = frame.left.depth.shape
    inside = (np.all(np.isfinite(px), axis=1) & (px[:, 0] >= 3) & (px[:, 0] < w - 3)
              & (px[:, 1] >= 3) & (px[:, 1] < h - 3))
    seen = np.zeros(len(feats), bool)
    iu = np.round(np.nan_to_num(px)).astype(int)
    for i in np.nonzero(inside & (facing > math.cos(math.radians(70.0))))[0]:
        u, v = iu[i]
        seen[i] = (frame.left.part[v, u] == kernels.PART_PROBE_BODY
                   and abs(float(frame.left.depth[v, u]) - xyz[i, 2]) < 1.0
                   and (hidden is None or not hidden[v, u]))
    per = np.bincount([f.line for f, s in zip(feats, seen, strict=True) if s],
                      minlength=design.n_lines)
    return int(np.sum(per >= per_line)) >= lines


def probe_from_border(scene: Scene, pose: FramePose, rng: np.random.Generator
                      ) -> FramePose | None:
    """The view with the camera moved so that the probe enters from the image's border.

    The camera moves across its image plane until 15-40 % of the probe's projected length is
    inside the image, its tip in view.

    Args:
        scene: The scene.
        pose: A view of the probe.
        rng: Draws the share left inside.

    Returns:
        The moved view; None where the probe's image is shorter than 10 px.
    """
    cam = scene.rig.left
    T_cam_probe = np.linalg.inv(pose.T_tissue_cam) @ pose.T_tissue_probe
    length = scene.probe.length_mm
    ends = apply_transform(T_cam_probe, np.array([[0.0, 0.0, -length], [0.0, 0.0, 0.0]]))
    px = cv2.projectPoints(ends, np.zeros(3), np.zeros(3), cam.K, cam.dist)[0].reshape(2, 2)
    back, tip = px
    v = back - tip
    if np.linalg.norm(v) < 10.0:
        return None
    v /= np.linalg.norm(v)
    inside_share = rng.uniform(0.15, 0.40)
    p = tip + inside_share * (back - tip)
    # how far p must move along v to reach the border
    steps = []
    for k, size in ((0, cam.width - 1), (1, cam.height - 1)):
        if v[k] > 1e-9:
            steps.append((size - p[k]) / v[k])
        elif v[k] < -1e-9:
            steps.append(-p[k] / v[k])
    shift_px = min(steps)
    depth = float(ends[:, 2].mean())
    move = np.eye(4)
    move[:2, 3] = -shift_px * v * depth / cam.K[0, 0]
    return replace(pose, T_tissue_cam=pose.T_tissue_cam @ np.linalg.inv(move))


def probe_outside_share(scene: Scene, pose: FramePose) -> float:
    """The share of the probe's axis (front face to back) projected outside the left image."""
    cam = scene.rig.left
    z = np.linspace(-scene.probe.length_mm, 0.0, 100)
    T_cam_probe = np.linalg.inv(pose.T_tissue_cam) @ pose.T_tissue_probe
    pts = apply_transform(T_cam_probe, np.column_stack([0 * z, 0 * z, z]))
    px = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist)[0].reshape(-1, 2)
    inside = (px[:, 0] >= 0) & (px[:, 0] < cam.width) & (px[:, 1] >= 0) & (px[:, 1] < cam.height)
    return 1.0 - float(inside.mean())
