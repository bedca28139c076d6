"""Camera and probe motion: random working poses, the rotation-stage protocol, smooth sweeps.

Working ranges follow the thesis: the probe tip 20-40 mm from the tissue along its axis, the
laparoscope 40-220 mm from the probe (ch. 3 and 7); the rotation stage turns the phantom in 10
steps of 36 degrees under a fixed camera and probe (ch. 7).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError
from radioguide.geometry.se3 import (
    axis_angle_to_matrix,
    invert_transform,
    look_at,
    make_transform,
    rotation_z,
)
from radioguide.sim.render import FramePose
from radioguide.sim.scene import Scene

__all__ = ["PoseRanges", "pivot_poses", "probe_pose", "random_poses", "rotation_stage_poses",
           "sweep_trajectory"]


@dataclass(frozen=True)
class PoseRanges:
    """Sampling ranges of random working poses.

    Attributes:
        probe_distance_mm: Tip-to-surface distance along the axis, mm.
        camera_distance_mm: Camera-centre-to-tip distance, mm.
        probe_tilt_deg: Largest angle between the probe axis and the surface normal.
        camera_tilt_deg: Largest angle between the camera direction and the surface normal.
        image_margin: Fraction of the image size the tip keeps from the border.
    """

    probe_distance_mm: tuple[float, float] = (20.0, 40.0)
    camera_distance_mm: tuple[float, float] = (40.0, 220.0)
    probe_tilt_deg: float = 40.0
    camera_tilt_deg: float = 45.0
    image_margin: float = 0.12

    def __post_init__(self) -> None:
        for lo, hi in (self.probe_distance_mm, self.camera_distance_mm):
            if not 0 < lo <= hi:
                raise ConfigError(f"a distance range must satisfy 0 < low <= high, got {lo}..{hi}")


def _tilted(normal: NDArray, max_tilt: float, rng: np.random.Generator) -> NDArray:
    """A unit vector within ``max_tilt`` radians of ``normal`` (uniform on the cap)."""
    cos_t = rng.uniform(np.cos(max_tilt), 1.0)
    sin_t = np.sqrt(1 - cos_t**2)
    phi = rng.uniform(0, 2 * np.pi)
    helper = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    return cos_t * normal + sin_t * (np.cos(phi) * e1 + np.sin(phi) * e2)


def probe_pose(axis: NDArray, tip: NDArray, roll: float) -> NDArray:
    """Probe pose with +z along ``axis``, rolled by ``roll`` about it."""
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, axis)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(axis, x), axis])
    return make_transform(R @ rotation_z(roll), tip)


def check_pose(scene: Scene, pose: FramePose, ranges: PoseRanges) -> bool:
    """Whether a pose is a valid working view.

    Valid means: the tip in both images, both cameras above the tissue and clear of the probe
    and grasper, and the axis meeting the tissue within the probe-distance range.
    """
    surf = scene.surface
    tip = pose.T_tissue_probe[:3, 3]
    axis = pose.T_tissue_probe[:3, 2]
    s = surf.intersect_ray(tip, axis)
    lo, hi = ranges.probe_distance_mm
    if not np.isfinite(s) or not lo - 1e-6 <= s <= hi + 1e-6:
        return False
    rig = scene.rig
    for cam, T_tc in ((rig.left, pose.T_tissue_cam),
                      (rig.right, pose.T_tissue_cam @ rig.T_left_right)):
        c = T_tc[:3, 3]
        if c[2] < float(surf.height(c[0], c[1])) + 5.0:
            return False
        p_cam = invert_transform(T_tc) @ np.append(tip, 1.0)
        if p_cam[2] <= 0:
            return False
        px = cam.project(p_cam[:3])
        margin = ranges.image_margin * min(cam.width, cam.height)
        if not bool(cam.in_image(px, margin=margin)):
            return False
        # Keep the lens away from the tools: the probe's back, cable and grasper shaft.
        local = invert_transform(pose.T_tissue_probe) @ np.append(c, 1.0)
        if np.hypot(local[0], local[1]) < scene.probe.radius_mm + 8.0 and local[2] < 5.0:
            return False
        cyl = scene.probe.cylinders(pose.T_tissue_probe)
        for k in range(cyl.shape[0]):
            R_lt = cyl[k, :9].reshape(3, 3)
            q = R_lt @ (c - cyl[k, 9:12])
            z0, z1 = cyl[k, 13], cyl[k, 14]
            if z0 - 10 <= q[2] <= z1 + 10 and np.hypot(q[0], q[1]) < cyl[k, 12] + 10.0:
                return False
    return True


def random_poses(scene: Scene, count: int, rng: np.random.Generator,
                 ranges: PoseRanges | None = None, max_tries: int = 200) -> list[FramePose]:
    """Independent random working poses (probe over the tissue, camera viewing it).

    Args:
        scene: The scene.
        count: Number of poses.
        rng: Random generator.
        ranges: Sampling ranges.
        max_tries: Attempts per pose before the request is declared impossible.

    Returns:
        The poses.

    Raises:
        ConfigError: If no valid pose is found (e.g. ranges that put the probe outside the view).
    """
    ranges = ranges or PoseRanges()
    return [_one_pose(scene, rng, ranges, max_tries) for _ in range(count)]


def _one_pose(scene: Scene, rng: np.random.Generator, ranges: PoseRanges,
              max_tries: int, centre_radius_mm: float | None = None) -> FramePose:
    surf = scene.surface
    x_min, x_max, y_min, y_max = scene.surface.extent_mm
    cx, cy = (x_min + x_max) / 2, (y_min + y_max) / 2
    for _ in range(max_tries):
        if centre_radius_mm is None:
            x = rng.uniform(x_min + 60, x_max - 60)
            y = rng.uniform(y_min + 50, y_max - 50)
        else:
            r = centre_radius_mm * np.sqrt(rng.uniform())
            a = rng.uniform(0, 2 * np.pi)
            x, y = cx + r * np.cos(a), cy + r * np.sin(a)
        target = np.array([x, y, float(surf.height(x, y))])
        n = surf.normal(x, y)
        axis = -_tilted(n, np.deg2rad(ranges.probe_tilt_deg), rng)
        dist = rng.uniform(*ranges.probe_distance_mm)
        tip = target - dist * axis
        T_tp = probe_pose(axis, tip, rng.uniform(0, 2 * np.pi))
        view_dir = _tilted(np.array([0, 0, 1.0]), np.deg2rad(ranges.camera_tilt_deg), rng)
        if abs(float(view_dir @ axis)) > np.cos(np.deg2rad(25)):
            continue  # seen end-on
        eye = tip + rng.uniform(*ranges.camera_distance_mm) * view_dir
        look = tip + 0.5 * (target - tip) + rng.normal(0, 4.0, 3)
        up = axis_angle_to_matrix(-view_dir * rng.uniform(-0.6, 0.6)) @ np.array([0, 1.0, 0])
        try:
            T_tc = look_at(eye, look, up)
        except ValueError:
            continue
        pose = FramePose(T_tissue_cam=T_tc, T_tissue_probe=T_tp)
        if check_pose(scene, pose, ranges):
            return pose
    raise ConfigError("no valid camera/probe pose found within the requested ranges "
                      "(is the probe outside the view?)")


def rotation_stage_poses(scene: Scene, n_setups: int, rng: np.random.Generator,
                         steps: int = 10, step_deg: float = 36.0,
                         ranges: PoseRanges | None = None) -> list[FramePose]:
    """The thesis's rotation-stage protocol: per camera-probe set-up, the phantom turns.

    The camera and probe stay fixed in the lab while the phantom turns about a vertical axis
    through its centre, giving ``steps`` tissue profiles per set-up (thesis ch. 7: 10 x 36 deg).
    A set-up is kept only if every stage position is a valid working view.

    Returns:
        ``n_setups * steps`` poses, set-up major.
    """
    base = ranges or PoseRanges(probe_distance_mm=(15.0, 60.0), camera_distance_mm=(50.0, 160.0))
    x_min, x_max, y_min, y_max = scene.surface.extent_mm
    centre = np.array([(x_min + x_max) / 2, (y_min + y_max) / 2, 0.0])
    out: list[FramePose] = []
    for _ in range(n_setups):
        for _ in range(200):
            p0 = _one_pose(scene, rng, base, 200, centre_radius_mm=45.0)
            setup = []
            for k in range(steps):
                phi = np.deg2rad(step_deg * k)
                T_lab_tissue = (make_transform(np.eye(3), centre)
                                @ make_transform(rotation_z(phi), np.zeros(3))
                                @ make_transform(np.eye(3), -centre))
                T_tissue_lab = invert_transform(T_lab_tissue)
                setup.append(FramePose(T_tissue_lab @ p0.T_tissue_cam,
                                       T_tissue_lab @ p0.T_tissue_probe))
            if all(check_pose(scene, p, base) for p in setup):
                out.extend(setup)
                break
        else:
            raise ConfigError("could not find a camera/probe set-up valid at every stage position")
    return out


def sweep_trajectory(scene: Scene, count: int, rng: np.random.Generator, fps: float = 25.0,
                     camera_motion_mm: float = 0.0, probe_distance_mm: float = 25.0,
                     camera_distance_mm: float | None = None,
                     fulcrum_mm: float | None = None,
                     probe_tilt_deg: float | None = None,
                     revisit_xy: Sequence[tuple[float, float]] = (),
                     revisit_frames: int = 75,
                     revisit_radius_mm: float = 10.0) -> list[FramePose]:
    """A smooth scan: the probe sweeps over the tissue, the camera still or drifting slowly.

    The probe's target point follows a Lissajous path over a 70 x 50 mm patch, the tip
    ``probe_distance_mm`` from the surface. The axis leans across the line of sight (the camera
    sees the probe from the side) and either follows the smoothed surface normal, which keeps
    its direction nearly constant, or, with ``fulcrum_mm``, turns about a fixed point that far
    behind the patch centre along the axis: a grasper through a trocar pivots about the
    abdominal wall (the fulcrum effect), so the probe looks at a point from several directions.

    Args:
        scene: The scene.
        count: Number of frames.
        rng: Random generator (chooses the patch and phases).
        fps: Frame rate, frames/s.
        camera_motion_mm: Amplitude of a slow camera drift, mm (0 = still).
        probe_distance_mm: Tip-to-surface distance, mm.
        camera_distance_mm: Distance of the camera from the patch centre, mm (it looks down
            at it obliquely, about 28 degrees from the vertical; default about 148).
        fulcrum_mm: Distance from the patch centre back to the pivot of the probe's axis, mm
            (None: no pivot). At 150 mm the axis turns by about +-13 degrees over the sweep.
        probe_tilt_deg: Angle between the axis and the smoothed surface normal, degrees (None:
            the axis mixes the normal with the lean as 0.25 : 0.78, about 60-70 degrees).
        revisit_xy: Tissue points (x, y, mm) the probe returns to after the sweep, as a
            surgeon homes in on what counted high: for each, a straight move there (at most
            40 mm/s) and ``revisit_frames`` frames of a three-petal rose of
            ``revisit_radius_mm`` about it, which crosses the point in three directions
            (one pass over a source leaves its position across the pass to the count level
            alone). The sweep's first ``count`` poses do not depend on them.
        revisit_frames: Frames of each rose.
        revisit_radius_mm: The rose's radius, mm.

    Returns:
        The poses, time-stamped: ``count`` of the sweep, then the revisits'.
    """
    surf = scene.surface
    x_min, x_max, y_min, y_max = surf.extent_mm
    cx = rng.uniform(x_min + 110, x_max - 110)
    cy = rng.uniform(y_min + 85, y_max - 85)
    centre = np.array([cx, cy, float(surf.height(cx, cy))])
    scale = 1.0 if camera_distance_mm is None else camera_distance_mm / float(np.hypot(70, 130))
    eye0 = centre + np.array([rng.uniform(-30, 30), -70.0 * scale, 130.0 * scale])
    # Lean the probe's back (cable, grasper) across the line of sight, so the camera sees the
    # probe from the side: "up" made perpendicular to the viewing direction, plus a sideways lean.
    view = (centre - eye0) / np.linalg.norm(centre - eye0)
    up_perp = np.array([0.0, 0.0, 1.0]) - view[2] * view
    up_perp /= np.linalg.norm(up_perp)
    side = np.cross(view, up_perp)
    if fulcrum_mm is not None and fulcrum_mm <= probe_distance_mm:
        raise ConfigError("the fulcrum must lie behind the probe's tip (fulcrum_mm > "
                          "probe_distance_mm)")

    def leaning_axis(x: float, y: float) -> NDArray[np.float64]:
        n = np.mean([surf.normal(x + dx, y + dy) for dx, dy in
                     ((-8, 0), (8, 0), (0, -8), (0, 8), (0, 0))], axis=0)
        n /= np.linalg.norm(n)
        lean = 0.6 * up_perp + 0.5 * side
        if probe_tilt_deg is None:
            n = 0.25 * n + lean
        else:
            lean -= (lean @ n) * n
            tilt = np.deg2rad(probe_tilt_deg)
            n = np.cos(tilt) * n + np.sin(tilt) * lean / np.linalg.norm(lean)
        return -n / np.linalg.norm(n)

    fulcrum = None if fulcrum_mm is None else centre - fulcrum_mm * leaning_axis(cx, cy)
    duration = count / fps
    w1, w2 = 2 * np.pi / max(duration, 1e-3) * np.array([1.0, 1.5])
    ph = rng.uniform(0, 2 * np.pi)
    path = [(cx + 35.0 * np.sin(w1 * i / fps), cy + 25.0 * np.sin(w2 * i / fps + ph))
            for i in range(count)]
    for centre_xy in revisit_xy:
        start = path[-1] if path else (float(centre_xy[0]), float(centre_xy[1]))
        path += _revisit_path(start, centre_xy, revisit_frames,
                              revisit_radius_mm, fps)
    poses = []
    for i, (x, y) in enumerate(path):
        t = i / fps
        target = np.array([x, y, float(surf.height(x, y))])
        if fulcrum is None:
            axis = leaning_axis(x, y)
        else:
            axis = (target - fulcrum) / np.linalg.norm(target - fulcrum)
        tip = target - probe_distance_mm * axis
        s = surf.intersect_ray(tip, axis)
        if np.isfinite(s):
            tip = tip + (s - probe_distance_mm) * axis
        T_tp = probe_pose(axis, tip, 0.4 * np.sin(0.5 * w1 * t))
        drift = camera_motion_mm * np.array([np.sin(0.3 * w1 * t), np.cos(0.2 * w1 * t) - 1, 0])
        T_tc = look_at(eye0 + drift, centre + np.array([0, 0, 15.0]), np.array([0, 1.0, 0]))
        poses.append(FramePose(T_tissue_cam=T_tc, T_tissue_probe=T_tp, time_s=t))
    return poses


def _revisit_path(start_xy: tuple[float, float], centre_xy: tuple[float, float], frames: int,
                  radius_mm: float, fps: float, speed_mm_s: float = 40.0
                  ) -> list[tuple[float, float]]:
    """Targets (x, y) of a straight move from ``start_xy`` and a three-petal rose about a point.

    The rose ``r = radius cos(3 phi)``, phi over [0, pi), starts at ``radius`` along +x and
    passes through the centre six times, in three directions.
    """
    cx, cy = centre_xy
    first = np.array([cx + radius_mm, cy])
    start = np.asarray(start_xy, dtype=np.float64)
    n_move = int(np.ceil(np.linalg.norm(first - start) / speed_mm_s * fps))
    out = [tuple(start + (first - start) * (k + 1) / n_move) for k in range(n_move)]
    phi = np.pi * np.arange(frames) / max(frames, 1)
    r = radius_mm * np.cos(3.0 * phi)
    out += list(zip(cx + r * np.cos(phi), cy + r * np.sin(phi), strict=True))
    return [(float(x), float(y)) for x, y in out]


def pivot_poses(scene: Scene, count: int, rng: np.random.Generator, cone_deg: float = 25.0,
                camera_distance_mm: float = 110.0, lift_mm: float = 0.3) -> list[FramePose]:
    """A pivot calibration: the probe's tip held in a divot, the probe rocked and turned.

    The camera stays still, looking at the divot (near the phantom's middle) obliquely, 68-76
    degrees from the vertical, from ``camera_distance_mm``; each pose tilts the probe up to
    ``cone_deg`` from the surface's normal, in any direction and turned by any angle about its
    axis, its tip ``lift_mm`` above the surface. Poses that show the probe end-on (within 25
    degrees of the view) are skipped.

    Args:
        scene: The scene.
        count: Number of poses.
        rng: Random generator.
        cone_deg: Largest tilt of the probe from the normal, degrees.
        camera_distance_mm: Distance from the lens to the divot, mm.
        lift_mm: Height of the tip above the surface (the divot's depth), mm.

    Returns:
        The poses (one camera pose for all).
    """
    surf = scene.surface
    x_min, x_max, y_min, y_max = surf.extent_mm
    x, y = (x_min + x_max) / 2 + rng.uniform(-20, 20), (y_min + y_max) / 2 + rng.uniform(-20, 20)
    normal = surf.normal(x, y)
    divot = np.array([x, y, float(surf.height(x, y))]) + lift_mm * normal
    elevation, azimuth = np.deg2rad(rng.uniform(68.0, 76.0)), rng.uniform(0, 2 * np.pi)
    view = np.array([np.sin(elevation) * np.cos(azimuth), np.sin(elevation) * np.sin(azimuth),
                     np.cos(elevation)])
    # look_at turns its "up" to the image's bottom; the tissue is wanted below
    T_tc = look_at(divot + camera_distance_mm * view, divot, np.array([0.0, 0.0, -1.0]))
    poses: list[FramePose] = []
    while len(poses) < count:
        axis = -_tilted(normal, np.deg2rad(cone_deg), rng)
        if abs(float(view @ axis)) > np.cos(np.deg2rad(25.0)):
            continue
        poses.append(FramePose(T_tissue_cam=T_tc, T_tissue_probe=probe_pose(
            axis, divot, rng.uniform(0, 2 * np.pi)), time_s=len(poses) / 25.0))
    return poses
