"""Configuration of a phantom scene: tissue, laparoscope, probe, lighting, laser, projector.

Every length is in mm, every angle given by a user in degrees. A :class:`Scene` is built once
per dataset (textures and surface are generated from the seed) and rendered many times.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from radioguide.errors import ConfigError, DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import make_transform, rotation_y
from radioguide.geometry.stereo import StereoRig
from radioguide.marker.design import MarkerDesign
from radioguide.marker.files import load_marker
from radioguide.sim.probe import MarkerTexture, ProbeModel, wrap_error
from radioguide.sim.sources import GammaSource, sample_sources
from radioguide.sim.surface import TissueSurface, make_phantom_surface
from radioguide.sim.texture import load_texture_image, procedural_tissue_texture, srgb_to_linear

__all__ = [
    "LaparoscopeConfig",
    "LaserConfig",
    "PhantomConfig",
    "ProjectorConfig",
    "RenderSettings",
    "Scene",
    "SceneConfig",
]


@dataclass(frozen=True)
class LaparoscopeConfig:
    """A 10 mm stereo laparoscope.

    Attributes:
        width: Image width, px.
        height: Image height, px.
        fov_x_deg: Horizontal field of view, degrees.
        baseline_mm: Distance between the two camera centres (4-5.5 mm is typical).
        toe_in_deg: Convergence of each camera towards the other, degrees.
        distortion: OpenCV distortion ``(k1, k2, p1, p2, k3)`` of both cameras.
    """

    width: int = 1280
    height: int = 1024
    fov_x_deg: float = 70.0
    baseline_mm: float = 5.0
    toe_in_deg: float = 0.0
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise ConfigError(f"image size {self.width}x{self.height} is too small (min 16x16)")
        if self.baseline_mm <= 0:
            raise ConfigError(f"stereo baseline must be positive, got {self.baseline_mm} mm")
        if not 10.0 <= self.fov_x_deg <= 150.0:
            raise ConfigError(f"field of view must be in [10, 150] degrees, got {self.fov_x_deg}")

    def rig(self) -> StereoRig:
        """The stereo rig: ``X_right = R X_left + T``, right camera at +x of the left one."""
        cam = PinholeCamera.from_fov(self.width, self.height, self.fov_x_deg,
                                     dist=np.asarray(self.distortion, dtype=np.float64))
        toe = np.deg2rad(self.toe_in_deg)
        # Right camera pose in the left frame: shifted by +baseline along x, turned towards -x.
        T_left_right = make_transform(rotation_y(-2.0 * toe), [self.baseline_mm, 0.0, 0.0])
        R = T_left_right[:3, :3].T
        T = -R @ T_left_right[:3, 3]
        return StereoRig(left=cam, right=cam, R=R, T=T)


@dataclass(frozen=True)
class RenderSettings:
    """How the sensor and shading behave.

    Attributes:
        exposure: Fixed linear gain, or None for auto exposure (median tissue level).
        auto_exposure_target: Linear level the median tissue pixel gets under auto exposure.
        shading: False renders flat albedo (no light, no specular): a fast baseline look.
        specular: Whether wet specular highlights are rendered.
        vignetting: Fractional brightness loss at the image corner.
        read_noise: Sensor read-noise standard deviation (linear units).
        shot_noise: Shot-noise variance per unit signal (linear units).
        motion_blur_samples: Sub-frame renders averaged between consecutive poses (1 = none).
        jpeg_quality: Re-encode RGB images as JPEG at this quality (None = lossless).
        coarse_step: Pixel stride of the ray caster's first pass.
    """

    exposure: float | None = None
    auto_exposure_target: float = 0.16
    shading: bool = True
    specular: bool = True
    vignetting: float = 0.35
    read_noise: float = 0.004
    shot_noise: float = 0.0008
    motion_blur_samples: int = 1
    jpeg_quality: int | None = None
    coarse_step: int = 8

    def __post_init__(self) -> None:
        if self.exposure is not None and self.exposure <= 0:
            raise ConfigError("exposure must be positive")
        if self.motion_blur_samples < 1:
            raise ConfigError("motion_blur_samples must be at least 1")
        if self.jpeg_quality is not None and not 1 <= self.jpeg_quality <= 100:
            raise ConfigError("jpeg_quality must be in [1, 100]")
        if not 0.0 <= self.vignetting < 1.0:
            raise ConfigError("vignetting must be in [0, 1)")


@dataclass(frozen=True)
class LaserConfig:
    """The 650 nm laser module in the probe (thesis ch. 7).

    Attributes:
        sigma_mm: Gaussian radius of the spot's core on the tissue, mm.
        halo_sigma_mm: Radius of the scattered halo, mm.
        halo_fraction: Peak of the halo relative to the core.
        gain: Exposure of the light-off images (the spot's core saturates red).
        color: Relative sensor response of R, G, B to 650 nm light.
    """

    sigma_mm: float = 0.35
    halo_sigma_mm: float = 2.0
    halo_fraction: float = 0.08
    gain: float = 4.0
    color: tuple[float, float, float] = (1.0, 0.10, 0.07)


@dataclass(frozen=True)
class ProjectorConfig:
    """A structured-light projector rigidly mounted beside the laparoscope.

    Attributes:
        width: Projector width, px.
        height: Projector height, px.
        fov_x_deg: Horizontal field of view, degrees.
        offset_mm: Projector centre in the left camera frame, mm.
        converge_mm: Distance along the left optical axis the projector is aimed at, mm.
        phase_period_px: Period of the phase-shift fringes in projector pixels.
        power: Projector irradiance scale relative to the laparoscope light.
    """

    width: int = 1024
    height: int = 768
    fov_x_deg: float = 50.0
    offset_mm: tuple[float, float, float] = (30.0, 0.0, 0.0)
    converge_mm: float = 120.0
    phase_period_px: float = 32.0
    power: float = 1.0


@dataclass(frozen=True)
class PhantomConfig:
    """The tissue phantom.

    Attributes:
        size_mm: ``(x, y)`` extent, mm (thesis: 300 x 210).
        relief_mm: Height of the tallest lobe, mm.
        spacing_mm: Surface control-point spacing, mm.
        texture_path: A user's tissue image, or None for the procedural texture.
        mm_per_texel: Texture resolution, mm.
        n_sources: Number of gamma sources hidden below the surface.
    """

    size_mm: tuple[float, float] = (300.0, 210.0)
    relief_mm: float = 30.0
    spacing_mm: float = 2.0
    texture_path: str | None = None
    mm_per_texel: float = 0.12
    n_sources: int = 3


@dataclass(frozen=True)
class SceneConfig:
    """Everything that defines a scene, serialisable to the dataset's metadata.

    Attributes:
        seed: Master seed: surface, texture and sources derive from it.
        phantom: The tissue phantom.
        laparoscope: The stereo laparoscope.
        render: Sensor and shading settings.
        laser: The laser module.
        projector: The structured-light projector.
        probe_variant: "plain" (dark probe, Jerry/Coffbee) or "marker".
        marker_path: A ``marker.json`` (``radioguide marker print``) for the "marker" variant;
            None uses the default dual-pattern design (``MarkerDesign.for_working_range()``).
        marker_texture_path: Instead of a marker.json, any image following the texture mapping,
            wrapped between ``marker_z_near_mm`` and ``marker_z_far_mm``.
        marker_z_near_mm: Tip-side edge of ``marker_texture_path``, mm from the front face.
        marker_z_far_mm: Far edge of ``marker_texture_path``, mm from the front face.
        grasper: Whether a grasper holds the probe.
        marker_wrap: How far off the strip is wrapped: ``(shift_mm, spin_deg, tilt_deg)``
            (:func:`radioguide.sim.probe.wrap_error`; zeros: exactly as designed).
    """

    seed: int = 0
    phantom: PhantomConfig = field(default_factory=PhantomConfig)
    laparoscope: LaparoscopeConfig = field(default_factory=LaparoscopeConfig)
    render: RenderSettings = field(default_factory=RenderSettings)
    laser: LaserConfig = field(default_factory=LaserConfig)
    projector: ProjectorConfig = field(default_factory=ProjectorConfig)
    probe_variant: str = "plain"
    marker_path: str | None = None
    marker_texture_path: str | None = None
    marker_z_near_mm: float = 4.0
    marker_z_far_mm: float = 30.0
    grasper: bool = True
    marker_wrap: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.probe_variant not in ("plain", "marker"):
            raise ConfigError(
                f"probe_variant must be 'plain' or 'marker', got {self.probe_variant!r}")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dictionary of the configuration."""
        return asdict(self)


class Scene:
    """A built scene: surface, texture, probe model, rig and sources, ready to render.

    Args:
        config: The scene configuration.
    """

    def __init__(self, config: SceneConfig | None = None) -> None:
        self.config = config or SceneConfig()
        cfg = self.config
        seeds = np.random.SeedSequence(cfg.seed).spawn(3)
        self.surface: TissueSurface = make_phantom_surface(
            cfg.phantom.size_mm, cfg.phantom.relief_mm, cfg.phantom.spacing_mm,
            seed=int(seeds[0].generate_state(1)[0]))
        if cfg.phantom.texture_path:
            self.texture = load_texture_image(cfg.phantom.texture_path, cfg.phantom.size_mm,
                                              cfg.phantom.mm_per_texel)
        else:
            self.texture = procedural_tissue_texture(cfg.phantom.size_mm, cfg.phantom.mm_per_texel,
                                                     seed=int(seeds[1].generate_state(1)[0]))
        marker: MarkerTexture | None = None
        if cfg.probe_variant == "marker":
            marker = self._load_marker(cfg)
        self.probe = ProbeModel(marker=marker, grasper=cfg.grasper)
        self.rig: StereoRig = cfg.laparoscope.rig()
        self.sources: list[GammaSource] = sample_sources(
            self.surface, cfg.phantom.n_sources, np.random.default_rng(seeds[2]))

    @staticmethod
    def _load_marker(cfg: SceneConfig) -> MarkerTexture:
        if cfg.marker_texture_path is not None and cfg.marker_path is None:
            img = cv2.imread(str(Path(cfg.marker_texture_path)), cv2.IMREAD_COLOR)
            if img is None:
                raise DataError(f"{cfg.marker_texture_path}: cannot read the marker texture")
            return MarkerTexture(albedo=srgb_to_linear(img[..., ::-1]),
                                 z_near_mm=cfg.marker_z_near_mm, z_far_mm=cfg.marker_z_far_mm,
                                 T_marker_probe=wrap_error(*cfg.marker_wrap,
                                                           cfg.marker_z_near_mm,
                                                           cfg.marker_z_far_mm))
        if cfg.marker_path is None:
            design = MarkerDesign.for_working_range()
            rgb = design.texture(40.0)
        else:
            marker = load_marker(cfg.marker_path)
            design = marker.design
            img = cv2.imread(str(marker.texture_path), cv2.IMREAD_COLOR)
            if img is None:
                raise DataError(f"{marker.texture_path}: cannot read the marker texture")
            rgb = img[..., ::-1]
        if abs(design.radius_mm - ProbeModel().radius_mm) > 1e-6:
            raise ConfigError(f"the marker is for a {design.radius_mm} mm radius probe; the "
                              f"phantom's probe has {ProbeModel().radius_mm} mm")
        faces = None
        if design.face_code and abs(design.body_length_mm - ProbeModel().length_mm) > 1e-6:
            raise ConfigError(f"the marker's face code is for a {design.body_length_mm} mm long "
                              f"probe; the phantom's probe is {ProbeModel().length_mm} mm")
        if design.face_code:
            faces = np.stack([srgb_to_linear(design.face_texture(face, 40.0))
                              for face in ("front", "back")])
        return MarkerTexture(albedo=srgb_to_linear(np.ascontiguousarray(rgb)),
                             z_near_mm=design.z_near_mm, z_far_mm=design.z_far_mm, faces=faces,
                             T_marker_probe=wrap_error(*cfg.marker_wrap, design.z_near_mm,
                                                       design.z_far_mm))
