"""Tissue textures for the phantom: procedural (seeded) or from a user's image.

A texture is a float32 array (H, W, 4): linear-light RGB albedo in [0, 1] and a wetness factor
in [0, 1] that scales the specular highlight. Texel ``(row j, column i)`` covers tissue-frame
``x in [i * s, (i + 1) * s)``, ``y in [j * s, (j + 1) * s)`` mm (``s`` = mm per texel); beyond the
texture it repeats mirrored, so the tissue continues past the phantom's edge.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError, DataError
from radioguide.utils.srgb import linear_to_srgb_u8, srgb_to_linear

__all__ = [
    "encode_texture_u8",
    "linear_to_srgb_u8",
    "load_texture_image",
    "procedural_tissue_texture",
    "srgb_to_linear",
    "tile_texture",
]

_BASE_RED = np.array([0.55, 0.13, 0.10], dtype=np.float32)
_PINK = np.array([0.72, 0.30, 0.25], dtype=np.float32)
_DARK_RED = np.array([0.36, 0.07, 0.06], dtype=np.float32)
_FAT = np.array([0.80, 0.60, 0.26], dtype=np.float32)
_ARTERY = np.array([0.30, 0.03, 0.04], dtype=np.float32)
_VEIN = np.array([0.26, 0.07, 0.13], dtype=np.float32)


def encode_texture_u8(texture: NDArray[np.float32]) -> NDArray[np.uint8]:
    """Pack a float texture for the renderer: sRGB-coded RGB and wetness * 255, uint8 (H, W, 4).

    Four bytes a texel keep the texture cache-friendly; 8-bit sRGB is the precision of a
    photograph, so nothing visible is lost.
    """
    out = np.empty(texture.shape, np.uint8)
    out[..., :3] = linear_to_srgb_u8(texture[..., :3])
    out[..., 3] = np.floor(np.clip(texture[..., 3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    return out


def tile_texture(texture_u8: NDArray[np.uint8], tile: int = 8) -> NDArray[np.uint8]:
    """Rearrange an (H, W, C) texture into (ceil(H/tile), ceil(W/tile), tile, tile, C) tiles.

    Texel (j, i) lands at ``[j // tile, i // tile, j % tile, i % tile]``; the edge is padded by
    repetition. The renderer reads tiles because neighbouring texels then share cache lines.
    """
    h, w, c = texture_u8.shape
    ph, pw = -(-h // tile) * tile, -(-w // tile) * tile
    padded = np.pad(texture_u8, ((0, ph - h), (0, pw - w), (0, 0)), mode="edge")
    tiles = padded.reshape(ph // tile, tile, pw // tile, tile, c).transpose(0, 2, 1, 3, 4)
    return np.ascontiguousarray(tiles)


def _noise(rng: np.random.Generator, shape: tuple[int, int], scale_px: float) -> NDArray:
    """Smooth noise with unit standard deviation and feature size ``scale_px``."""
    h, w = shape
    gh, gw = max(2, int(np.ceil(h / scale_px)) + 2), max(2, int(np.ceil(w / scale_px)) + 2)
    base = rng.standard_normal((gh, gw)).astype(np.float32)
    up = cv2.resize(base, (int(gw * scale_px), int(gh * scale_px)), interpolation=cv2.INTER_CUBIC)
    up = up[:h, :w]
    return (up - up.mean()) / max(float(up.std()), 1e-6)


def _smoothstep(edge0: float, edge1: float, x: NDArray) -> NDArray:
    t = np.clip((x - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _draw_vessels(rng: np.random.Generator, shape: tuple[int, int], px_per_mm: float,
                  count: int) -> tuple[NDArray, NDArray]:
    """Branching vessel masks (arteries, veins) drawn as anti-aliased random-walk polylines."""
    h, w = shape
    shift = 4  # sub-pixel precision of cv2.polylines
    masks = [np.zeros(shape, np.float32), np.zeros(shape, np.float32)]
    stack = [(rng.uniform(0, w), rng.uniform(0, h), rng.uniform(0, 2 * np.pi),
              rng.uniform(0.7, 1.4), int(rng.integers(0, 2)), 0) for _ in range(count)]
    while stack:
        x, y, ang, width_mm, kind, depth = stack.pop()
        pts = [(x, y)]
        length_mm = rng.uniform(25, 70) / (1 + depth)
        step_mm = 0.8
        for _ in range(int(length_mm / step_mm)):
            ang += rng.normal(0, 0.18)
            x += np.cos(ang) * step_mm * px_per_mm
            y += np.sin(ang) * step_mm * px_per_mm
            pts.append((x, y))
            if depth < 3 and rng.random() < 0.025:
                side = rng.choice([-1.0, 1.0])
                stack.append((x, y, ang + side * rng.uniform(0.4, 1.1), width_mm * 0.62, kind,
                              depth + 1))
        poly = (np.array(pts) * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
        thick = max(1, round(width_mm * px_per_mm))
        cv2.polylines(masks[kind], [poly], False, 1.0, thickness=thick, lineType=cv2.LINE_AA,
                      shift=shift)
    blur = max(0.6, 0.15 * px_per_mm)
    return tuple(cv2.GaussianBlur(m, (0, 0), blur) for m in masks)


def procedural_tissue_texture(size_mm: tuple[float, float], mm_per_texel: float = 0.12,
                              seed: int = 0) -> NDArray[np.float32]:
    """A seeded tissue texture: multi-scale colour variation, vessels, fat, wet sheen.

    Args:
        size_mm: ``(size_x, size_y)`` area to cover, mm.
        mm_per_texel: Texel size in mm.
        seed: Random seed.

    Returns:
        (H, W, 4) float32: linear RGB albedo and wetness.
    """
    if mm_per_texel <= 0:
        raise ConfigError("texture resolution must be positive")
    rng = np.random.default_rng(seed)
    ppm = 1.0 / mm_per_texel
    shape = (int(np.ceil(size_mm[1] * ppm)), int(np.ceil(size_mm[0] * ppm)))
    n_large = _noise(rng, shape, 35 * ppm)
    n_mid = _noise(rng, shape, 9 * ppm)
    n_fine = _noise(rng, shape, 1.6 * ppm)
    n_speck = _noise(rng, shape, 0.35 * ppm)
    mix = _smoothstep(-1.2, 1.2, 0.7 * n_large + 0.5 * n_mid)[..., None]
    color = _DARK_RED * (1 - mix) + _PINK * mix
    color = 0.5 * color + 0.5 * _BASE_RED
    color = color * (1.0 + 0.10 * n_fine[..., None] + 0.05 * n_speck[..., None])
    fat = 0.85 * _smoothstep(0.9, 1.8, _noise(rng, shape, 16 * ppm) + 0.2 * n_mid)[..., None]
    color = color * (1 - fat) + _FAT * (1.0 + 0.08 * n_fine[..., None]) * fat
    artery, vein = _draw_vessels(rng, shape, ppm, count=14)
    a = np.clip(artery, 0, 1)[..., None] * 0.85
    v = np.clip(vein, 0, 1)[..., None] * 0.6
    color = color * (1 - a) + _ARTERY * a
    color = color * (1 - v) + _VEIN * v
    wet = np.clip(0.55 + 0.3 * _noise(rng, shape, 5 * ppm) + 0.15 * n_fine, 0.05, 1.0)
    wet = wet * (1.0 - 0.5 * fat[..., 0])
    out = np.empty((*shape, 4), np.float32)
    out[..., :3] = np.clip(color, 0.0, 1.0)
    out[..., 3] = wet
    return out


def load_texture_image(path: str | os.PathLike[str], size_mm: tuple[float, float],
                       mm_per_texel: float = 0.12) -> NDArray[np.float32]:
    """A user's tissue photograph as a texture covering the phantom (resized to fit).

    Args:
        path: An image file readable by OpenCV (sRGB assumed).
        size_mm: ``(size_x, size_y)`` area it must cover, mm.
        mm_per_texel: Texel size in mm.

    Returns:
        (H, W, 4) float32: linear RGB albedo and a uniform wetness of 0.6.
    """
    p = Path(path)
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None:
        raise DataError(f"{p}: cannot read the texture image")
    shape = (int(np.ceil(size_mm[1] / mm_per_texel)), int(np.ceil(size_mm[0] / mm_per_texel)))
    img = cv2.resize(img, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
    out = np.empty((*shape, 4), np.float32)
    out[..., :3] = srgb_to_linear(img[..., ::-1])
    out[..., 3] = 0.6
    return out
