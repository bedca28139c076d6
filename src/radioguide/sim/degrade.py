"""Real imaging conditions the phantom's clean render lacks: a seeded, switchable degradation model.

On its own renders the tracker finds the probe on every frame; on a printed marker over a real
tissue photograph, lit from the laparoscope's tip, it found 27 of 40 (issue 23). What makes
real frames harder is put on the render here, each factor a field of :class:`Degradations`
with a severity in [0, 1] (``SEVERITY``: mild 1/3, moderate 2/3, severe 1), all of them
seeded. The order is physical: the marker as printed and what lies on it, then the scene, the
optics, the sensor and the recorder.

The marker (:func:`radioguide.sim.degrade_ops`, on the pixels of the printed strip, located
from the view's depth and the true probe pose):

- ``glare``: a laminated or glossy print's specular lobe where the cylinder faces the light at
  the lens, saturating at moderate and severe;
- ``paper``: off-white, slightly yellow paper and ink that is not quite black (less contrast);
- ``print_blur``: a printer's blur of 0.08-0.25 mm on the strip;
- ``fluid``: blood or fluid over 8-25 % of the strip; ``jaws``: a grasper's jaws across the
  strip, 2.3-7 mm wide.

The scene: ``instrument``, a second instrument behind the probe; ``shadow``, the instruments'
shadow from a light beside the lens, and ``dark_surround``, dark tissue along one side of the
probe (:mod:`radioguide.sim.degrade_light`: the renderer lights from the lens, so neither is
in its images); ``haze``, smoke; and
``background`` (a user's tissue image or video, :class:`Background`) in place of the phantom's
tissue. The optics: ``defocus`` (depth of field focused on the tissue) and ``motion_blur``
(the probe's streak). The sensor: ``exposure`` (auto-exposure 0.5-1.5 EV off), ``noise``
(Poisson-Gaussian at low light), ``colour_cast`` (white balance). The recorder:
``compression``, JPEG at the bits per pixel of surgical recorders (OpenCV's FFmpeg here has no
H.264 encoder; docs/phantom.md gives the figures). Two factors change the scene instead
(:meth:`Degradations.scene_config`): ``distortion`` (barrel distortion, k1 down to -0.3, in the
rig the tracker is given) and ``seam`` (the strip wrapped off: up to 1.5 mm, 5 and 1.5 deg).

The light at the lens with inverse-square fall-off, vignetting and auto-exposure on the tissue
are the renderer's own (:class:`~radioguide.sim.scene.RenderSettings`): a far probe is dark.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError, DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.sim import degrade_light as light
from radioguide.sim import degrade_ops as ops
from radioguide.sim.render import RenderedFrame
from radioguide.sim.scene import Scene, SceneConfig

__all__ = ["FACTORS", "SCENE_FACTORS", "SEVERITY", "Background", "Degradations", "Degrader"]

SEVERITY: dict[str, float] = {"off": 0.0, "mild": 1.0 / 3.0, "moderate": 2.0 / 3.0,
                              "severe": 1.0}
# the image factors in the order they are applied (the marker, the scene, optics, sensor)
FACTORS: tuple[str, ...] = ("paper", "print_blur", "glare", "fluid", "jaws", "instrument",
                            "shadow", "dark_surround", "haze", "defocus", "motion_blur",
                            "exposure", "colour_cast", "noise", "compression")
SCENE_FACTORS: tuple[str, ...] = ("distortion", "seam")


@dataclass(frozen=True)
class Degradations:
    """How far each factor departs from the clean render: 0 off, 1 severe.

    Attributes:
        paper, print_blur, glare, fluid, jaws, instrument, shadow, dark_surround, haze,
        defocus, motion_blur, exposure, colour_cast, noise, compression: The image factors
            (module docstring).
        distortion, seam: The scene factors (:meth:`scene_config`).
        background: A tissue image or video in place of the phantom's tissue (None: the
            phantom's).
        seed: Seeds where the random factors fall (blobs, directions, casts, noise).
    """

    paper: float = 0.0
    print_blur: float = 0.0
    glare: float = 0.0
    fluid: float = 0.0
    jaws: float = 0.0
    instrument: float = 0.0
    shadow: float = 0.0
    dark_surround: float = 0.0
    haze: float = 0.0
    defocus: float = 0.0
    motion_blur: float = 0.0
    exposure: float = 0.0
    colour_cast: float = 0.0
    noise: float = 0.0
    compression: float = 0.0
    distortion: float = 0.0
    seam: float = 0.0
    background: str | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in (*FACTORS, *SCENE_FACTORS):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"degradation {name} must be a severity in [0, 1], got "
                                  f"{value}")

    @classmethod
    def only(cls, factor: str, level: str | float, **kwargs: Any) -> Degradations:
        """One factor at a level (``"mild"``, ``"moderate"``, ``"severe"`` or a number)."""
        if factor not in (*FACTORS, *SCENE_FACTORS):
            raise ConfigError(f"unknown degradation {factor!r}; one of "
                              f"{', '.join((*FACTORS, *SCENE_FACTORS))}")
        values: dict[str, Any] = {factor: severity(level)}
        return replace(cls(**kwargs), **values)

    @classmethod
    def all_at(cls, level: str | float, **kwargs: Any) -> Degradations:
        """Every factor at one level."""
        values: dict[str, Any] = dict.fromkeys((*FACTORS, *SCENE_FACTORS), severity(level))
        return replace(cls(**kwargs), **values)

    @property
    def active(self) -> list[str]:
        """The factors that are on."""
        return [n for n in (*FACTORS, *SCENE_FACTORS) if getattr(self, n) > 0]

    def scene_config(self, base: SceneConfig) -> SceneConfig:
        """``base`` with the scene factors: barrel distortion, the strip wrapped off."""
        cfg = base
        if self.distortion > 0:
            k1 = -0.3 * self.distortion
            cfg = replace(cfg, laparoscope=replace(cfg.laparoscope,
                                                   distortion=(k1, 0.4 * k1 * k1, 0, 0, 0)))
        if self.seam > 0:
            rng = np.random.default_rng(self.seed + 7919)
            sign = rng.choice([-1.0, 1.0], 3)
            s = self.seam
            cfg = replace(cfg, marker_wrap=(float(sign[0] * 1.5 * s), float(sign[1] * 5.0 * s),
                                            float(sign[2] * 1.5 * s)))
        return cfg

    def to_dict(self) -> dict[str, object]:
        """Plain values (for a benchmark's or a dataset's metadata)."""
        return asdict(self)


def severity(level: str | float) -> float:
    """A severity from a level name or a number in [0, 1]."""
    if isinstance(level, str):
        if level not in SEVERITY:
            raise ConfigError(f"unknown severity {level!r}; one of {', '.join(SEVERITY)}")
        return SEVERITY[level]
    return float(level)


class Background:
    """A user's tissue image or video, resized to the frames (a video: one frame per index).

    Args:
        path: An image or a video file.
        size: (width, height) of the frames.

    Raises:
        DataError: If the file is missing or holds no image.
    """

    def __init__(self, path: str | Path, size: tuple[int, int]) -> None:
        self.path, self.size = Path(path), size
        if not self.path.is_file():
            raise DataError(f"{self.path}: background file not found")
        image = cv2.imread(str(self.path), cv2.IMREAD_COLOR)
        self._frames: list[NDArray[np.uint8]] = []
        if image is not None:
            self._frames.append(self._fit(image))
        else:
            cap = cv2.VideoCapture(str(self.path))
            while len(self._frames) < 500:  # at most 20 s at 25 f/s (then it loops)
                ok, bgr = cap.read()
                if not ok:
                    break
                self._frames.append(self._fit(bgr))
            cap.release()
        if not self._frames:
            raise DataError(f"{self.path}: neither an image nor a video OpenCV can read")

    def _fit(self, bgr: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """Cropped to the frames' aspect ratio about the centre, resized, RGB."""
        h, w = bgr.shape[:2]
        tw, th = self.size
        scale = max(tw / w, th / h)
        cw, ch = min(w, round(tw / scale)), min(h, round(th / scale))
        x0, y0 = (w - cw) // 2, (h - ch) // 2
        crop = bgr[y0:y0 + ch, x0:x0 + cw]
        return np.ascontiguousarray(cv2.resize(crop, (tw, th),
                                               interpolation=cv2.INTER_AREA)[..., ::-1])

    def frame(self, index: int) -> NDArray[np.uint8]:
        """(H, W, 3) uint8 RGB background of frame ``index``."""
        return self._frames[index % len(self._frames)]


class Degrader:
    """Puts :class:`Degradations` on a scene's rendered frames.

    Render with ``Scene(degradations.scene_config(config))`` for the scene factors, then
    :meth:`apply` to each view.

    Args:
        scene: The rendered scene (probe geometry, marker span).
        degradations: The factors.
    """

    def __init__(self, scene: Scene, degradations: Degradations) -> None:
        self.scene, self.deg = scene, degradations
        lap = scene.config.laparoscope
        self.background = (Background(degradations.background, (lap.width, lap.height))
                           if degradations.background is not None else None)

    def apply(self, frame: RenderedFrame, view: str = "left", index: int = 0
              ) -> NDArray[np.uint8]:
        """The view's image under the degradations.

        Args:
            frame: A frame of the scene.
            view: ``"left"`` or ``"right"``.
            index: The frame's number (seeds it; picks a background video's frame).

        Returns:
            (H, W, 3) uint8 RGB.
        """
        return self.apply_covered(frame, view, index)[0]

    def apply_covered(self, frame: RenderedFrame, view: str = "left", index: int = 0
                      ) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
        """The view's image under the degradations, and where something lies over the strip.

        Args:
            frame: A frame of the scene.
            view: ``"left"`` or ``"right"``.
            index: The frame's number (seeds it; picks a background video's frame).

        Returns:
            (H, W, 3) uint8 RGB, and (H, W) bool: the pixels the grasper's jaws (their whole
            band, over the strip and the casing beside it) or blood (where more than half
            opaque) lie over.
        """
        rendered = frame.left if view == "left" else frame.right
        rig = self.scene.rig
        camera: PinholeCamera = rig.left if view == "left" else rig.right
        T = frame.truth.T_cam_probe if view == "left" else \
            frame.truth.T_right_left @ frame.truth.T_cam_probe
        probe = self.scene.probe
        marker = probe.marker
        span = (marker.z_near_mm, marker.z_far_mm) if marker is not None else (0.0, 0.0)
        rng = np.random.default_rng([self.deg.seed, index, 0 if view == "left" else 1])
        # the same blobs, directions and casts in both views of a frame: seeded by frame only
        shared = np.random.default_rng([self.deg.seed, index])
        image = ops.to_linear(rendered.rgb)
        d = self.deg
        if self.background is not None:
            image = ops.replace_tissue(image, rendered.part, ops.to_linear(
                self.background.frame(index)))
        geo = ops.ProbeGeometry.of(rendered.depth, rendered.part, camera, T, probe.radius_mm,
                                   span, image)
        covered = np.zeros(rendered.part.shape, bool)

        def fluid(im: ops.Image) -> ops.Image:
            cover = ops.fluid_cover(geo, d.fluid, shared)
            covered[cover > 0.5] = True
            return ops.fluid(im, geo, cover)

        def jaws(im: ops.Image) -> ops.Image:
            band = ops.jaws_cover(geo, d.jaws, shared)
            covered[band] = True
            return ops.jaws(im, geo, band)

        steps = {
            "paper": lambda im: ops.paper(im, geo, d.paper),
            "print_blur": lambda im: ops.print_blur(im, geo, camera, d.print_blur),
            "glare": lambda im: ops.glare(im, geo, d.glare),
            "fluid": fluid,
            "jaws": jaws,
            "instrument": lambda im: ops.instrument(im, rendered.part, d.instrument, shared),
            "shadow": lambda im: light.shadow(im, rendered.depth, rendered.part, camera, T,
                                              probe, d.shadow, shared),
            "dark_surround": lambda im: light.dark_surround(im, rendered.part, camera, T, probe,
                                                            d.dark_surround, shared),
            "haze": lambda im: ops.haze(im, d.haze, shared),
            "defocus": lambda im: ops.defocus(im, rendered.depth, rendered.part, camera,
                                              d.defocus),
            "motion_blur": lambda im: ops.motion_blur(im, geo, d.motion_blur, shared),
            "exposure": lambda im: ops.exposure(im, d.exposure, shared),
            "colour_cast": lambda im: ops.colour_cast(im, d.colour_cast, shared),
            "noise": lambda im: ops.noise(im, d.noise, rng),
        }
        for name in FACTORS:
            if name in steps and getattr(d, name) > 0:
                image = steps[name](image)
        out = ops.to_srgb(image)
        if d.compression > 0:
            out = ops.jpeg(out, d.compression)
        return out, covered
