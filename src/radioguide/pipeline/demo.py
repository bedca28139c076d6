"""The built-in demo: a scanning session on the phantom with hidden sources, end to end.

The phantom renders a stereo laparoscope (still, or drifting slowly) watching the marked
probe sweep over the tissue; two 99mTc sources sit under the sweep, at different depths.
Counts are simulated from the true probe pose with the count model (Poisson, one reading per
frame). The pipeline only sees the images and the counts; the truth is used to score it
afterwards.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.counts import CountModel, SourceInCamera
from radioguide.geometry.se3 import invert_transform
from radioguide.marker.design import MarkerDesign
from radioguide.pipeline.session import ArPipeline, FrameOutput, PipelineConfig
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory
from radioguide.sim.sources import GammaSource

__all__ = ["DemoConfig", "DemoResult", "place_sources", "run_demo", "sources_in_camera"]


@dataclass(frozen=True)
class DemoConfig:
    """Demo settings.

    Attributes:
        frames: Video frames.
        fps: Frame rate.
        width: Image width, px.
        height: Image height, px.
        seed: Random seed (scene, sweep, counts).
        source_depths_mm: Depths of the hidden sources.
        source_activity_mbq: Their activity.
        camera_motion_mm: Amplitude of a slow camera drift (0: still); the pipeline then
            registers every frame to the first.
        camera_distance_mm: Camera to the scanned patch, mm.
        fulcrum_mm: The probe's axis pivots about a point this far behind the patch (the
            trocar's fulcrum effect), so it looks at the tissue from changing directions.
    """

    frames: int = 200
    fps: float = 25.0
    width: int = 640
    height: int = 512
    seed: int = 0
    source_depths_mm: tuple[float, ...] = (5.0, 10.0)
    source_activity_mbq: float = 2.0
    camera_motion_mm: float = 0.0
    camera_distance_mm: float = 100.0
    fulcrum_mm: float | None = None
    probe_tilt_deg: float | None = None


@dataclass
class DemoResult:
    """Per-frame outputs with the truth beside them.

    Attributes:
        outputs: The pipeline's outputs (images included).
        first_image: The first left frame (for the report's map figure).
        true_points_px: (F, 2) true sensing-point pixels (NaN when missed).
        true_points_mm: (F, 3) true sensing points, camera frame.
        sources_surface_mm: (S, 3) surface points straight above the sources, camera frame.
        sources_depth_mm: (S,) their depths.
        pipeline: The pipeline (its gamma map).
        seconds: Wall time of the run (rendering excluded).
        render_seconds: Wall time of the rendering.
    """

    outputs: list[FrameOutput]
    first_image: NDArray[np.uint8]
    true_points_px: NDArray[np.float64]
    true_points_mm: NDArray[np.float64]
    sources_surface_mm: NDArray[np.float64]
    sources_depth_mm: NDArray[np.float64]
    pipeline: ArPipeline
    seconds: float
    render_seconds: float
    extra: dict[str, Any] = field(default_factory=dict)


def place_sources(scene: Scene, targets: NDArray[np.float64], depths_mm: tuple[float, ...],
                  activity_mbq: float, separation_mm: float = 35.0) -> list[GammaSource]:
    """Sources under the sweep where it passes most often, at least ``separation_mm`` apart.

    A surgeon scans around what counts high; a source the sweep only grazes would test the
    sweep, not the map.

    Args:
        scene: The phantom (its surface).
        targets: (N, 3) points the probe aimed at, tissue frame, mm.
        depths_mm: One source per depth below the surface, mm.
        activity_mbq: Activity of each source, MBq.
        separation_mm: Least distance between sources, mm.

    Returns:
        The sources (2 mm radius), tissue frame.
    """
    xy = targets[:, :2]
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    density = (dist < 10.0).sum(1).astype(float)
    chosen: list[int] = []
    for _ in depths_mm:
        score = density.copy()
        for i in chosen:
            score[dist[i] < separation_mm] = -1.0
        chosen.append(int(np.argmax(score)))
    out = []
    for i, depth in zip(chosen, depths_mm, strict=True):
        x, y = float(targets[i, 0]), float(targets[i, 1])
        z = float(scene.surface.height(x, y)) - depth
        out.append(GammaSource((x, y, z), depth, 2.0, activity_mbq))
    return out


def sources_in_camera(scene: Scene, T_cam_tissue: NDArray[np.float64]
                      ) -> tuple[list[SourceInCamera], NDArray[np.float64]]:
    """The scene's sources in a camera frame, and the surface point above each.

    Args:
        scene: The phantom with its sources.
        T_cam_tissue: (4, 4) tissue frame to the camera frame.

    Returns:
        The sources for the count model (with the tissue's normal above them), and (S, 3) the
        surface points straight above them (tissue z), camera frame, mm.
    """
    R, t = T_cam_tissue[:3, :3], T_cam_tissue[:3, 3]
    sources, above = [], []
    for s in scene.sources:
        x, y, _ = s.position_mm
        n = np.asarray(scene.surface.normal(x, y), dtype=np.float64).reshape(3)
        sources.append(SourceInCamera(R @ np.array(s.position_mm) + t, s.depth_mm,
                                      s.activity_mbq, R @ n))
        above.append(R @ np.array([x, y, float(scene.surface.height(x, y))]) + t)
    return sources, np.array(above).reshape(-1, 3)


def run_demo(config: DemoConfig | None = None,
             progress: Callable[[int, int], None] | None = None) -> DemoResult:
    """Simulate the session and run the pipeline on it.

    Args:
        config: Demo settings.
        progress: Called with ``(done, total)`` after each frame.

    Returns:
        The outputs and the truth.
    """
    cfg = config or DemoConfig()
    scene = Scene(SceneConfig(seed=cfg.seed, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=cfg.width, height=cfg.height)))
    renderer = Renderer(scene)
    rng = np.random.default_rng([cfg.seed, 5])
    poses = sweep_trajectory(scene, cfg.frames, rng, fps=cfg.fps,
                             camera_motion_mm=cfg.camera_motion_mm,
                             camera_distance_mm=cfg.camera_distance_mm,
                             fulcrum_mm=cfg.fulcrum_mm, probe_tilt_deg=cfg.probe_tilt_deg)
    hits = np.array([p.T_tissue_probe[:3, 3] + 25.0 * p.T_tissue_probe[:3, 2] for p in poses])
    scene.sources = place_sources(scene, hits, cfg.source_depths_mm, cfg.source_activity_mbq)
    sources_cam, above = sources_in_camera(scene, invert_transform(poses[0].T_tissue_cam))
    model = CountModel()
    pipeline = ArPipeline(scene.rig, MarkerDesign.for_working_range(),
                          PipelineConfig(camera_moves=cfg.camera_motion_mm > 0), model)
    dwell = 1.0 / cfg.fps
    outputs: list[FrameOutput] = []
    true_px = np.full((cfg.frames, 2), np.nan)
    true_mm = np.full((cfg.frames, 3), np.nan)
    run_s = render_s = 0.0
    first = None
    for i, pose in enumerate(poses):
        t0 = time.perf_counter()
        frame = renderer.render_frame(pose, seed=i)
        render_s += time.perf_counter() - t0
        truth = frame.truth
        if truth.intersection_visible["left"]:
            true_px[i] = truth.intersection_px["left"]
            true_mm[i] = truth.intersection_mm
        rate = model.rate(truth.tip_mm, truth.axis_dir, sources_cam, elapsed_s=i * dwell)
        counts = model.sample(rate, dwell, rng)
        t0 = time.perf_counter()
        outputs.append(pipeline.process(frame.left.rgb, frame.right.rgb, i * dwell, counts,
                                        dwell))
        run_s += time.perf_counter() - t0
        if first is None:
            first = frame.left.rgb
        if progress is not None:
            progress(i + 1, cfg.frames)
    pipeline.finish()
    assert first is not None
    return DemoResult(outputs, first, true_px, true_mm, above,
                      np.array(cfg.source_depths_mm, dtype=np.float64), pipeline, run_s,
                      render_s)
