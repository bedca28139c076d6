"""Structured light on the phantom: a projector's Gray-code and phase-shift pattern stacks.

The Gray-code stack is OpenCV's (``cv2.structured_light.GrayCodePattern``: each column and row
bit followed by its inverse, then a white and a black image for the shadow masks), so its
decoder reads phantom captures directly. The phase-shift stack is three fringes shifted by
2 pi / 3 along the projector's columns, then the same three inverted (shifted by pi). The
laparoscope light is off during the capture, as in thesis chapter 5.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import invert_transform, look_at
from radioguide.sim import shading_kernels
from radioguide.sim.render import FramePose, Renderer, _mix

__all__ = ["Pattern", "StructuredLightCapture", "pattern_stack", "projector_model",
           "projector_patterns", "render_structured_light"]


@dataclass(frozen=True)
class Pattern:
    """One projected image.

    Attributes:
        name: ``gray_col_03``, ``gray_col_03_inv``, ..., ``white``, ``black``, ``phase_0``, ...
        image: (H_p, W_p) float32 projector intensity in [0, 1], or None for a phase fringe
            (evaluated exactly at the continuous projector column instead of sampled).
        phase_offset: Fringe phase offset, radians (phase patterns only).
    """

    name: str
    image: NDArray[np.float32] | None
    phase_offset: float = 0.0


@dataclass
class StructuredLightCapture:
    """Captured pattern images of one view and the truth behind them.

    Attributes:
        images: name -> (H, W, 3) uint8 image.
        projector_u: (H, W) float64 exact projector column of each pixel's surface point (NaN
            where the projector does not light it).
        projector_v: (H, W) float64 exact projector row (NaN likewise).
    """

    images: dict[str, NDArray[np.uint8]]
    projector_u: NDArray[np.float64]
    projector_v: NDArray[np.float64]


def projector_model(renderer: Renderer) -> tuple[PinholeCamera, NDArray[np.float64]]:
    """The projector's intrinsics and its pose in the left camera frame (``T_cam_projector``)."""
    cfg = renderer.scene.config.projector
    cam = PinholeCamera.from_fov(cfg.width, cfg.height, cfg.fov_x_deg)
    T_cam_proj = look_at(np.asarray(cfg.offset_mm, dtype=np.float64),
                         np.array([0.0, 0.0, cfg.converge_mm]), np.array([0.0, -1.0, 0.0]))
    return cam, T_cam_proj


def pattern_stack(renderer: Renderer) -> list[Pattern]:
    """Gray-code (with inverses, white, black) then phase-shift (with inverses) patterns."""
    cfg = renderer.scene.config.projector
    return projector_patterns(cfg.width, cfg.height)


def projector_patterns(width: int, height: int) -> list[Pattern]:
    """The pattern stack of a ``width`` x ``height`` projector (see :func:`pattern_stack`)."""
    gc = cv2.structured_light.GrayCodePattern.create(width, height)
    ok, images = gc.generate()
    if not ok:
        raise RuntimeError("OpenCV could not generate Gray-code patterns")
    n_col = int(np.ceil(np.log2(width)))
    out: list[Pattern] = []
    for k, img in enumerate(images):
        bit, inverse = divmod(k, 2)
        axis, idx = ("col", bit) if bit < n_col else ("row", bit - n_col)
        name = f"gray_{axis}_{idx:02d}" + ("_inv" if inverse else "")
        out.append(Pattern(name, (np.asarray(img, np.float32) / 255.0)))
    white = np.ones((height, width), np.float32)
    out += [Pattern("white", white), Pattern("black", np.zeros_like(white))]
    for inv in (False, True):
        for k in range(3):
            off = 2.0 * np.pi * k / 3.0 + (np.pi if inv else 0.0)
            out.append(Pattern(f"phase_{k}" + ("_inv" if inv else ""), None, off))
    return out


def render_structured_light(renderer: Renderer, pose: FramePose, seed: int,
                            ambient: float = 0.01) -> dict[str, StructuredLightCapture]:
    """Render every pattern in both cameras (laparoscope light off).

    Args:
        renderer: The scene's renderer.
        pose: Camera and probe poses.
        seed: Noise seed.
        ambient: Residual ambient light, relative to the projector's white.

    Returns:
        ``{"left": capture, "right": capture}``.
    """
    proj_cam, T_cam_proj = projector_model(renderer)
    T_tissue_proj = pose.T_tissue_cam @ T_cam_proj
    proj_depth = renderer.geometry(proj_cam, T_tissue_proj, pose.T_tissue_probe).depth.copy()
    proj_depth[proj_depth <= 0] = 0.0
    T_proj_tissue = invert_transform(T_tissue_proj)
    patterns = pattern_stack(renderer)
    cfg = renderer.scene.config.projector
    out: dict[str, StructuredLightCapture] = {}
    for k, (name, cam, T_tc) in enumerate(renderer.views(pose)):
        gb = renderer.geometry(cam, T_tc, pose.T_tissue_probe)
        h, w = cam.height, cam.width
        up, vp, factor = np.empty((h, w)), np.empty((h, w)), np.empty((h, w))
        shading_kernels.projector_lookup(
            renderer.rays(cam), np.ascontiguousarray(T_tc[:3, :3]),
            np.ascontiguousarray(T_tc[:3, 3]), gb.depth, gb.part, gb.normal,
            np.ascontiguousarray(T_proj_tissue[:3, :3]), np.ascontiguousarray(T_tissue_proj[:3, 3]),
            proj_cam.K, proj_depth, up, vp, factor)
        lit = factor > 0
        iu = np.clip(np.nan_to_num(np.floor(up + 0.5), nan=0), 0, cfg.width - 1).astype(np.intp)
        iv = np.clip(np.nan_to_num(np.floor(vp + 0.5), nan=0), 0, cfg.height - 1).astype(np.intp)
        irr = (factor * 1.0e4 * cfg.power).astype(np.float32)
        white_rad = gb.albedo * (irr * (1.0 + ambient))[..., None]
        gain = renderer.auto_gain(white_rad, np.where(lit, gb.part, 0).astype(np.uint8))
        images: dict[str, NDArray[np.uint8]] = {}
        for j, pat in enumerate(patterns):
            if pat.image is not None:
                val = np.where(lit, pat.image[iv, iu], 0.0)
            else:
                val = np.where(lit, 0.5 + 0.5 * np.cos(
                    2.0 * np.pi * np.nan_to_num(up) / cfg.phase_period_px + pat.phase_offset), 0.0)
            rad = gb.albedo * (irr * (val + ambient)).astype(np.float32)[..., None]
            images[pat.name] = renderer.finish(np.ascontiguousarray(rad, np.float32), cam, gain,
                                               _mix(seed, k, 10 + j), jpeg=False)
        out[name] = StructuredLightCapture(images=images, projector_u=np.where(lit, up, np.nan),
                                           projector_v=np.where(lit, vp, np.nan))
    return out
