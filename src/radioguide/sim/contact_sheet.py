"""A contact sheet of the degradation model: every factor at every severity, one probe view.

Rows are the factors of :mod:`radioguide.sim.degrade` (and all of them together), columns the
clean render and the mild, moderate and severe levels, each tile the same crop about the
probe's strip, so a person can judge at a glance whether the phantom looks like their footage.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.sim import kernels
from radioguide.sim.degrade import FACTORS, SCENE_FACTORS, SEVERITY, Degradations, Degrader
from radioguide.sim.motion import PoseRanges, random_poses
from radioguide.sim.render import FramePose, RenderedFrame, Renderer
from radioguide.sim.scene import Scene, SceneConfig

__all__ = ["contact_sheet", "side_on_pose"]

_LEVELS = ("mild", "moderate", "severe")
_LABEL_W = 150


def _crop_box(probe: NDArray[np.bool_], aspect: float) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)`` about the probe's pixels, widened to ``aspect`` (w / h)."""
    h, w = probe.shape
    vs, us = np.nonzero(probe)
    if not len(vs):
        return 0, 0, w, h
    cx, cy = 0.5 * (us.min() + us.max()), 0.5 * (vs.min() + vs.max())
    bw = max(1.6 * (us.max() - us.min() + 1), 1.6 * (vs.max() - vs.min() + 1) * aspect,
             0.15 * w)
    bh = bw / aspect
    if bh > h:
        bh, bw = float(h), h * aspect
    x0 = int(np.clip(cx - bw / 2, 0, w - bw))
    y0 = int(np.clip(cy - bh / 2, 0, h - bh))
    return x0, y0, x0 + int(bw), y0 + int(bh)


def side_on_pose(scene: Scene, rng: np.random.Generator, ranges: PoseRanges,
                 candidates: int = 12) -> FramePose:
    """The most side-on of a few random working views: the strip seen across its width."""
    def along_view(p: FramePose) -> float:
        to_camera = p.T_tissue_cam[:3, 3] - p.T_tissue_probe[:3, 3]
        return abs(float(to_camera @ p.T_tissue_probe[:3, 2] / np.linalg.norm(to_camera)))

    return min(random_poses(scene, candidates, rng, ranges), key=along_view)


def _label(tile: NDArray[np.uint8], text: str) -> None:
    cv2.putText(tile, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(tile, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1,
                cv2.LINE_AA)


def contact_sheet(config: SceneConfig, background: str | None = None, seed: int = 0,
                  camera_distance_mm: tuple[float, float] = (90.0, 120.0),
                  tile_width: int = 280,
                  progress: Callable[[int, int], None] | None = None) -> NDArray[np.uint8]:
    """Render the sheet.

    Args:
        config: The scene (its probe gets the marker; its render settings are kept).
        background: A tissue image or video in place of the phantom's tissue in every tile.
        seed: Seeds the view and the degradations.
        camera_distance_mm: Camera-to-probe distance range of the view, mm.
        tile_width: Width of a tile, px.
        progress: Called with (tiles done, tiles) as it goes.

    Returns:
        (H, W, 3) uint8 RGB sheet.
    """
    config = replace(config, probe_variant="marker", seed=seed)
    scene = Scene(config)
    pose = side_on_pose(scene, np.random.default_rng(seed),
                        PoseRanges(camera_distance_mm=camera_distance_mm, image_margin=0.25))
    clean = Renderer(scene).render_frame(pose, seed=seed)
    lap = config.laparoscope
    body = np.isin(clean.left.part, (kernels.PART_PROBE_BODY, kernels.PART_PROBE_FACE))
    box = _crop_box(body, lap.width / lap.height)
    tile_h = round(tile_width * lap.height / lap.width)
    rows = [*FACTORS, *SCENE_FACTORS, "all"]
    total, done = len(rows) * (1 + len(_LEVELS)), 0
    sheet_rows = []
    for name in rows:
        tiles = [np.zeros((tile_h, _LABEL_W, 3), np.uint8)]
        _label(tiles[0], name.replace("_", " "))
        for level in ("off", *_LEVELS):
            if level == "off":
                deg = Degradations(background=background, seed=seed)
            elif name == "all":
                deg = Degradations.all_at(level, background=background, seed=seed)
            else:
                deg = Degradations.only(name, level, background=background, seed=seed)
            image = _render(scene, config, deg, pose, clean, seed)
            x0, y0, x1, y1 = box
            tile = cv2.resize(np.ascontiguousarray(image[y0:y1, x0:x1]), (tile_width, tile_h),
                              interpolation=cv2.INTER_AREA)
            if name == rows[0]:
                _label(tile, f"{level} ({SEVERITY[level]:.2f})")
            tiles.append(tile)
            done += 1
            if progress is not None:
                progress(done, total)
        sheet_rows.append(np.hstack(tiles))
    return np.ascontiguousarray(np.vstack(sheet_rows))


def _render(scene: Scene, config: SceneConfig, deg: Degradations, pose: FramePose,
            clean: RenderedFrame, seed: int) -> NDArray[np.uint8]:
    """The left view under ``deg`` (rendered again where a scene factor is on)."""
    frame = clean
    if any(getattr(deg, f) > 0 for f in SCENE_FACTORS):
        scene = Scene(deg.scene_config(config))
        frame = Renderer(scene).render_frame(pose, seed=seed)
    return Degrader(scene, deg).apply(frame, "left", seed)
