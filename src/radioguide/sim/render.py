"""Render phantom views with exact ground truth.

:class:`Renderer` ray-casts a view into a G-buffer (depth, part id, albedo, normal) and shades
it three ways: under the laparoscope light, by the laser alone, and by the structured-light
projector. :meth:`Renderer.render_frame` renders both cameras of the stereo laparoscope and the
frame's ground truth (poses, the probe axis and its exact intersection with the tissue).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import apply_transform, invert_transform, make_transform
from radioguide.sim import kernels, shading_kernels
from radioguide.sim.scene import Scene
from radioguide.sim.texture import encode_texture_u8, srgb_to_linear, tile_texture

__all__ = ["FramePose", "FrameTruth", "GBuffer", "RenderedFrame", "RenderedView", "Renderer"]

_MATERIALS = np.array([
    # r, g, b, ks, shininess, texture mode (0 flat, 1 tissue, 2 marker)
    [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],  # nothing
    [0.0, 0.0, 0.0, 0.6, 70.0, 1.0],  # tissue (albedo and wetness from the texture)
    [0.025, 0.025, 0.028, 0.25, 30.0, 2.0],  # probe body
    [0.035, 0.035, 0.035, 0.3, 40.0, 0.0],  # probe front face
    [0.015, 0.015, 0.015, 0.1, 10.0, 0.0],  # cable
    [0.12, 0.125, 0.13, 0.6, 60.0, 0.0],  # grasper (steel)
])

_FACE_KS = 0.08  # a printed face label is far less glossy than the probe's casing
_SRGB_LUT = shading_kernels.srgb_lut()
_SRGB_DECODE = srgb_to_linear(np.arange(256, dtype=np.uint8)).astype(np.float64)


@dataclass(frozen=True)
class FramePose:
    """Where the left camera and the probe are, in the tissue frame.

    Attributes:
        T_tissue_cam: (4, 4) left camera pose.
        T_tissue_probe: (4, 4) probe pose.
        time_s: Time stamp of the frame, s.
    """

    T_tissue_cam: NDArray[np.float64]
    T_tissue_probe: NDArray[np.float64]
    time_s: float = 0.0


@dataclass
class GBuffer:
    """Per-pixel result of the ray caster.

    Attributes:
        depth: (H, W) float64 camera z, mm (0 where the ray hits nothing).
        part: (H, W) uint8 part id (see :mod:`radioguide.sim.kernels`).
        albedo: (H, W, 3) float32 linear albedo.
        normal: (H, W, 3) float32 unit normal, tissue frame.
        spec: (H, W, 2) float32 specular strength and exponent.
        local: (H, W, 3) float32 hit point in the part's own frame (probe frame for the probe).
        radiance: (H, W, 3) float32 linear radiance under the laparoscope light.
    """

    depth: NDArray[np.float64]
    part: NDArray[np.uint8]
    albedo: NDArray[np.float32]
    normal: NDArray[np.float32]
    spec: NDArray[np.float32]
    local: NDArray[np.float32]
    radiance: NDArray[np.float32]


@dataclass
class RenderedView:
    """One camera's images and per-pixel truth.

    Attributes:
        rgb: (H, W, 3) uint8 image under the laparoscope light (laser off).
        depth: (H, W) float32 z in mm, 0 where nothing.
        part: (H, W) uint8 part id.
        laser_on: (H, W, 3) uint8, light off and laser on (None unless asked for).
        laser_off: (H, W, 3) uint8, light off and laser off (None unless asked for).
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    part: NDArray[np.uint8]
    laser_on: NDArray[np.uint8] | None = None
    laser_off: NDArray[np.uint8] | None = None

    @property
    def tool_mask(self) -> NDArray[np.bool_]:
        """Pixels showing the probe, its cable or the grasper."""
        return self.part >= kernels.PART_PROBE_BODY

    @property
    def probe_mask(self) -> NDArray[np.bool_]:
        """Pixels showing the probe body or its front face."""
        return (self.part == kernels.PART_PROBE_BODY) | (self.part == kernels.PART_PROBE_FACE)


@dataclass
class FrameTruth:
    """Exact ground truth of one stereo frame (all camera-frame values in the left camera).

    Attributes:
        T_cam_probe: (4, 4) probe to left camera.
        T_right_left: (4, 4) left camera to right camera.
        T_tissue_cam: (4, 4) left camera to tissue frame.
        tip_mm: (3,) probe tip (front-face centre), left camera frame.
        axis_dir: (3,) unit probe axis (towards the tissue), left camera frame.
        intersection_mm: (3,) axis-surface intersection, left camera frame (NaN on a miss).
        tip_to_surface_mm: Distance from the tip to the intersection along the axis (NaN).
        intersection_px: {"left", "right"} -> (2,) pixel (NaN if missed, hidden or outside).
        intersection_visible: {"left", "right"} -> whether the point is seen in that image.
        tip_px: {"left", "right"} -> (2,) projection of the tip.
    """

    T_cam_probe: NDArray[np.float64]
    T_right_left: NDArray[np.float64]
    T_tissue_cam: NDArray[np.float64]
    tip_mm: NDArray[np.float64]
    axis_dir: NDArray[np.float64]
    intersection_mm: NDArray[np.float64]
    tip_to_surface_mm: float
    intersection_px: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    intersection_visible: dict[str, bool] = field(default_factory=dict)
    tip_px: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (NaN kept as NaN; the dataset writer maps it to null)."""
        return {
            "T_cam_probe": self.T_cam_probe.tolist(),
            "T_right_left": self.T_right_left.tolist(),
            "T_tissue_cam": self.T_tissue_cam.tolist(),
            "tip_mm": self.tip_mm.tolist(),
            "axis_dir": self.axis_dir.tolist(),
            "intersection_mm": self.intersection_mm.tolist(),
            "tip_to_surface_mm": self.tip_to_surface_mm,
            "intersection_px": {k: v.tolist() for k, v in self.intersection_px.items()},
            "intersection_visible": dict(self.intersection_visible),
            "tip_px": {k: v.tolist() for k, v in self.tip_px.items()},
        }


@dataclass
class RenderedFrame:
    """A stereo frame: both views and the ground truth."""

    left: RenderedView
    right: RenderedView
    truth: FrameTruth
    time_s: float = 0.0


class _CameraCache:
    """Per-camera constants: viewing rays and vignetting."""

    def __init__(self, camera: PinholeCamera, vignetting: float) -> None:
        h, w = camera.height, camera.width
        self.gbuffer = GBuffer(
            depth=np.zeros((h, w)), part=np.zeros((h, w), np.uint8),
            albedo=np.zeros((h, w, 3), np.float32), normal=np.zeros((h, w, 3), np.float32),
            spec=np.zeros((h, w, 2), np.float32), local=np.zeros((h, w, 3), np.float32),
            radiance=np.zeros((h, w, 3), np.float32))
        self.rays = np.ascontiguousarray(camera.pixel_rays())
        xn = self.rays[..., 0] * camera.K[0, 0]
        yn = self.rays[..., 1] * camera.K[1, 1]
        r2 = (xn**2 + yn**2) / (camera.width**2 / 4.0 + camera.height**2 / 4.0)
        self.vignette = np.ascontiguousarray((1.0 - vignetting * r2).clip(0.05, 1.0))


class Renderer:
    """Renders a :class:`~radioguide.sim.scene.Scene`.

    Args:
        scene: The scene.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._settings = scene.config.render
        marker = scene.probe.marker
        self._marker = (marker.albedo if marker is not None else np.zeros((1, 1, 3), np.float32))
        self._z_near = marker.z_near_mm if marker is not None else 0.0
        self._z_far = marker.z_far_mm if marker is not None else 1.0
        self._wrap = np.ascontiguousarray(
            (marker.T_marker_probe if marker is not None else np.eye(4))[:3], dtype=np.float64)
        faces = marker.faces if marker is not None else None
        self._faces = faces if faces is not None else np.zeros((2, 2, 2, 3), np.float32)
        self._face_s = (faces.shape[1] / (2 * scene.probe.radius_mm) if faces is not None
                        else 0.0)
        self._materials = _MATERIALS.copy()
        if marker is None:
            self._materials[kernels.PART_PROBE_BODY, 5] = 0.0
        if not self._settings.specular or not self._settings.shading:
            self._materials[:, 3] = 0.0
        self._caches: dict[tuple[int, int, bytes], _CameraCache] = {}
        self._texture_tiles = tile_texture(encode_texture_u8(scene.texture))

    def rays(self, camera: PinholeCamera) -> NDArray[np.float64]:
        """(H, W, 3) viewing rays ``(x/z, y/z, 1)`` of every pixel of ``camera`` (cached)."""
        return self._cache(camera).rays

    def _cache(self, camera: PinholeCamera) -> _CameraCache:
        key = (camera.width, camera.height, camera.K.tobytes() + camera.dist.tobytes())
        if key not in self._caches:
            self._caches[key] = _CameraCache(camera, self._settings.vignetting)
        return self._caches[key]

    @cached_property
    def _tissue_args(self) -> tuple:
        s = self.scene.surface
        return (s.coefficients, s.x0, s.y0, 1.0 / s.spacing_mm, s.max_height_mm, s.max_slope)

    def geometry(self, camera: PinholeCamera, T_tissue_cam: NDArray[np.float64],
                 T_tissue_probe: NDArray[np.float64],
                 light_cam: NDArray[np.float64] | None = None) -> GBuffer:
        """Ray-cast one view and shade it under the laparoscope light.

        Args:
            camera: The camera's intrinsics.
            T_tissue_cam: (4, 4) camera pose in the tissue frame.
            T_tissue_probe: (4, 4) probe pose in the tissue frame.
            light_cam: (3,) light position in this camera's frame, mm (default: the lens).

        Returns:
            The G-buffer, with the radiance under the light. Its arrays are reused: they stay
            valid until the next call with a camera of the same intrinsics (copy what you keep).
        """
        cache = self._cache(camera)
        gb = cache.gbuffer
        cyl = self.scene.probe.cylinders(T_tissue_probe)
        light = apply_transform(T_tissue_cam, np.zeros(3) if light_cam is None else light_cam)
        kernels.geometry_pass(
            cache.rays, np.ascontiguousarray(T_tissue_cam[:3, :3]),
            np.ascontiguousarray(T_tissue_cam[:3, 3]), *self._tissue_args,
            cyl, _cylinder_boxes(cyl, invert_transform(T_tissue_cam)), self._settings.coarse_step,
            self._texture_tiles, *self.scene.texture.shape[:2], _SRGB_DECODE, 0.0, 0.0,
            1.0 / self.scene.config.phantom.mm_per_texel,
            self._marker, self._z_near, self._z_far, self._wrap, self._faces, self._face_s,
            _FACE_KS * (self._materials[kernels.PART_PROBE_FACE, 3] > 0), self._materials, light,
            self._settings.shading, gb.depth, gb.part, gb.albedo, gb.normal, gb.spec, gb.local,
            gb.radiance)
        return gb

    def tissue_depth(self, camera: PinholeCamera, T_tissue_cam: NDArray[np.float64]
                     ) -> NDArray[np.float32]:
        """The tissue's true depth map with every instrument out of view.

        Args:
            camera: The camera's intrinsics.
            T_tissue_cam: (4, 4) camera pose in the tissue frame.

        Returns:
            (H, W) depth along the optical axis, mm; 0 where a ray meets no tissue.
        """
        away = make_transform(np.eye(3), T_tissue_cam[:3, 3] + [0.0, 0.0, 1e5])
        gb = self.geometry(camera, T_tissue_cam, away)
        return np.where(gb.part == kernels.PART_TISSUE, gb.depth, 0.0).astype(np.float32)

    def laser_radiance(self, camera: PinholeCamera, T_tissue_cam: NDArray[np.float64],
                       gbuffer: GBuffer, T_tissue_probe: NDArray[np.float64],
                       tip_to_surface_mm: float) -> NDArray[np.float32]:
        """Linear radiance of the laser spot alone (laparoscope light off)."""
        out = np.zeros(gbuffer.albedo.shape, np.float32)
        if not np.isfinite(tip_to_surface_mm):
            return out
        las = self.scene.config.laser
        shading_kernels.shade_laser(
            self._cache(camera).rays, np.ascontiguousarray(T_tissue_cam[:3, :3]),
            np.ascontiguousarray(T_tissue_cam[:3, 3]), gbuffer.depth, gbuffer.part,
            gbuffer.albedo, np.ascontiguousarray(T_tissue_probe[:3, 3]),
            np.ascontiguousarray(T_tissue_probe[:3, 2]), float(tip_to_surface_mm),
            las.sigma_mm, las.halo_sigma_mm, las.halo_fraction,
            np.asarray(las.color, np.float64), out)
        return out

    def finish(self, radiance: NDArray[np.float32], camera: PinholeCamera, gain: float,
               seed: int, jpeg: bool = True) -> NDArray[np.uint8]:
        """Sensor model: exposure gain, vignetting, noise, sRGB, 8 bits (and JPEG if set)."""
        out = np.empty(radiance.shape, np.uint8)
        st = self._settings
        shading_kernels.finish_image(radiance, float(gain), self._cache(camera).vignette,
                                     st.shot_noise, st.read_noise, np.uint64(seed), _SRGB_LUT, out)
        if jpeg and st.jpeg_quality is not None:
            ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY,
                                                           st.jpeg_quality])
            out = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
        return out

    def auto_gain(self, radiance: NDArray[np.float32], part: NDArray[np.uint8]) -> float:
        """Exposure gain: fixed if set, else the median tissue luminance to the target level."""
        st = self._settings
        if st.exposure is not None:
            return float(st.exposure)
        sub = (slice(None, None, 4), slice(None, None, 4))
        lum = radiance[sub] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
        vals = lum[part[sub] == kernels.PART_TISSUE]
        if vals.size == 0:
            return 1.0
        return float(st.auto_exposure_target / max(float(np.median(vals)), 1e-9))

    def _truth(self, pose: FramePose) -> FrameTruth:
        scene = self.scene
        T_cam_tissue = invert_transform(pose.T_tissue_cam)
        T_cam_probe = T_cam_tissue @ pose.T_tissue_probe
        tip_t = pose.T_tissue_probe[:3, 3]
        axis_t = pose.T_tissue_probe[:3, 2]
        s = scene.surface.intersect_ray(tip_t, axis_t)
        hit_t = tip_t + s * axis_t if np.isfinite(s) else np.full(3, np.nan)
        truth = FrameTruth(T_cam_probe=T_cam_probe, T_right_left=scene.rig.T_right_left,
                           T_tissue_cam=pose.T_tissue_cam.copy(), tip_mm=T_cam_probe[:3, 3].copy(),
                           axis_dir=T_cam_probe[:3, 2].copy(),
                           intersection_mm=apply_transform(T_cam_tissue, hit_t),
                           tip_to_surface_mm=float(s))
        cyl = scene.probe.cylinders(pose.T_tissue_probe)
        for name, cam, T_tc in self.views(pose):
            T_ct = invert_transform(T_tc)
            truth.tip_px[name] = cam.project(apply_transform(T_ct, tip_t))
            px = np.full(2, np.nan)
            visible = False
            if np.isfinite(s):
                p = cam.project(apply_transform(T_ct, hit_t))
                o = T_tc[:3, 3]
                d = hit_t - o
                t_hit, _ = kernels.first_hit(o[0], o[1], o[2], d[0], d[1], d[2], 1e-9,
                                             *self._tissue_args, cyl)
                unoccluded = t_hit > 0 and (1.0 - t_hit) * np.linalg.norm(d) < 1e-3
                if unoccluded and bool(cam.in_image(p)):
                    px, visible = p, True
            truth.intersection_px[name] = px
            truth.intersection_visible[name] = visible
        return truth

    def views(self, pose: FramePose) -> list[tuple[str, PinholeCamera, NDArray[np.float64]]]:
        """``(name, camera, T_tissue_cam)`` of the left and right views of a frame pose."""
        rig = self.scene.rig
        return [("left", rig.left, pose.T_tissue_cam),
                ("right", rig.right, pose.T_tissue_cam @ rig.T_left_right)]

    def render_frame(self, pose: FramePose, seed: int, laser: bool = False,
                     previous: FramePose | None = None) -> RenderedFrame:
        """Render both cameras and the ground truth of one frame.

        Args:
            pose: Camera and probe poses.
            seed: Noise seed of this frame (the same seed gives the same bytes).
            laser: Also render the light-off images with the laser on and off.
            previous: The previous frame's pose, for motion blur.

        Returns:
            The frame.
        """
        truth = self._truth(pose)
        rig = self.scene.rig
        light_left = np.array([rig.baseline_mm / 2.0, 0.0, 0.0])  # light at the rig's centre
        n_blur = self._settings.motion_blur_samples if previous is not None else 1
        sub_poses = _interpolate_poses(previous, pose, n_blur) if n_blur > 1 else [pose]
        views: dict[str, RenderedView] = {}
        gain: float | None = None
        for k, (name, cam, T_tc) in enumerate(self.views(pose)):
            T_cam_left = invert_transform(T_tc) @ pose.T_tissue_cam
            light = apply_transform(T_cam_left, light_left)
            acc = None
            for sp in sub_poses[:-1]:  # motion blur: earlier sub-frames first
                T_sub = sp.T_tissue_cam @ invert_transform(pose.T_tissue_cam) @ T_tc
                rad = self.geometry(cam, T_sub, sp.T_tissue_probe, light).radiance
                acc = rad.copy() if acc is None else acc + rad
            gb = self.geometry(cam, T_tc, pose.T_tissue_probe, light)  # the frame's own pose
            radiance = gb.radiance if acc is None else (acc + gb.radiance) / len(sub_poses)
            if gain is None:
                gain = self.auto_gain(radiance, gb.part)
            rgb = self.finish(radiance, cam, gain, _mix(seed, k, 0))
            depth = gb.depth.astype(np.float32)  # the ray caster writes 0 where nothing
            view = RenderedView(rgb=rgb, depth=depth, part=gb.part.copy())
            if laser:
                lr = self.laser_radiance(cam, T_tc, gb, pose.T_tissue_probe,
                                         truth.tip_to_surface_mm)
                lg = self.scene.config.laser.gain
                view.laser_on = self.finish(lr, cam, lg, _mix(seed, k, 1))
                view.laser_off = self.finish(np.zeros_like(lr), cam, lg, _mix(seed, k, 2))
            views[name] = view
        return RenderedFrame(left=views["left"], right=views["right"], truth=truth,
                             time_s=pose.time_s)


def _cylinder_boxes(cyl: NDArray[np.float64], T_cam_tissue: NDArray[np.float64]
                    ) -> NDArray[np.float64]:
    """Per cylinder, the bounding rectangle of its projection in ideal normalised coordinates.

    Perspective projection maps the cylinder's bounding box (convex) into the convex hull of its
    projected corners, so the rectangle around those corners is conservative; a box reaching
    behind the camera gets an unbounded rectangle.
    """
    boxes = np.empty((cyl.shape[0], 4))
    signs = np.array([[sx, sy] for sx in (-1, 1) for sy in (-1, 1)], dtype=np.float64)
    for k in range(cyl.shape[0]):
        R_tl = cyl[k, :9].reshape(3, 3).T
        r, z0, z1 = cyl[k, 12:15]
        corners = np.array([[sx * r, sy * r, z] for sx, sy in signs for z in (z0, z1)])
        pts = apply_transform(T_cam_tissue, corners @ R_tl.T + cyl[k, 9:12])
        if np.any(pts[:, 2] <= 1e-6):
            boxes[k] = (-np.inf, np.inf, -np.inf, np.inf)
        else:
            xn, yn = pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]
            boxes[k] = (xn.min(), xn.max(), yn.min(), yn.max())
    return boxes


def _mix(seed: int, view: int, kind: int) -> int:
    """A 64-bit noise seed for (frame seed, view, image kind)."""
    return int(np.random.SeedSequence([int(seed), view, kind]).generate_state(1, np.uint64)[0])


def _interpolate_poses(a: FramePose | None, b: FramePose, n: int) -> list[FramePose]:
    """``n`` poses evenly spaced in time over the exposure from ``a`` to ``b`` (SE(3) slerp)."""
    if a is None:
        return [b]
    out = []
    for frac in (np.arange(n) + 1.0) / n:
        mats = []
        for Ta, Tb in ((a.T_tissue_cam, b.T_tissue_cam), (a.T_tissue_probe, b.T_tissue_probe)):
            slerp = Slerp([0.0, 1.0], Rotation.from_matrix([Ta[:3, :3], Tb[:3, :3]]))
            R = slerp([frac]).as_matrix()[0]
            mats.append(make_transform(R, (1 - frac) * Ta[:3, 3] + frac * Tb[:3, 3]))
        out.append(FramePose(mats[0], mats[1], (1 - frac) * a.time_s + frac * b.time_s))
    return out
