"""End-to-end speed of the main job at 1280 x 720: frames/s and per-stage latency.

Phantom stereo frames of the marked probe sweeping over the tissue (rendered first, not timed)
go through the pipeline (tracking, surface, sensing point and footprint, gamma map, overlay)
five ways: the surface recomputed every frame, every 10th frame (fused), fixed after the first,
and in a background thread (``surface_async``: continuously, or at most every 10th frame) while
the frames go on with the last surface. Updates after the first surface search only the depths
it spans (+-25 %) and match only the rows where the probe sensed on the last frame (+-10 % of
the image height); the first row, every frame with the whole frame and depth range searched
each time, is the baseline, and rows show updates of the whole frame (all depths or the narrowed
ones) or without the right view's cross-check. Poses are tracked as by default (the right view
joins when the left pose is loose); one row tracks in the left image only; the last three run
OpenCV on one thread instead of two. "surfaces" counts the frames on which a new surface came
into use. "steady" leaves out the first frame (the tracker's full search and the first stereo
surface). The mean latency per stage is printed beside the total. Target: >= 30 frames/s end
to end on this CPU.

Run: ``.venv/bin/python bench/pipeline_speed.py``.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from radioguide.gamma import CountModel
from radioguide.marker import MarkerDesign
from radioguide.runtime import ArPipeline, PipelineConfig
from radioguide.runtime.pipeline import STAGES
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory
from radioguide.surface.stereo import StereoConfig

N_FRAMES = 60


def main() -> None:
    scene = Scene(SceneConfig(seed=0, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=1280, height=720)))
    renderer = Renderer(scene)
    # the first seconds of an 8 s sweep: the probe moves at a surgeon's ~30 mm/s
    poses = sweep_trajectory(scene, 200, np.random.default_rng(0))[:N_FRAMES]
    frames = [renderer.render_frame(p, seed=i) for i, p in enumerate(poses)]
    rng = np.random.default_rng(1)
    counts = rng.poisson(5, N_FRAMES)
    design = MarkerDesign.for_working_range()
    print(f"1280 x 720, {N_FRAMES} frames, 2 threads for OpenCV unless said; mean ms per frame")
    head = " | ".join(f"{s:>8}" for s in STAGES)
    print(f"{'surface update':<46} | {head} | {'total':>7} | {'frames/s':>8} | "
          f"{'steady':>6} | surfaces | point err | detected")
    print("-" * 133)
    half = StereoConfig(downscale=2)
    whole = {"update_depth_margin": None, "update_band": None}
    rows = (("every frame, whole frame and range (baseline)", {"surface_every": 1, **whole}),
            ("every frame, whole frame", {"surface_every": 1, "update_band": None}),
            ("every frame", {"surface_every": 1}),
            ("every 10th frame, whole frame and range", {"surface_every": 10, **whole}),
            ("every 10th frame, whole frame", {"surface_every": 10, "update_band": None}),
            ("every 10th frame", {"surface_every": 10}),
            ("every 10th frame, no cross-check", {"surface_every": 10,
                                                  "update_cross_check": False}),
            ("first frame only", {"surface_every": 0}),
            ("first frame only, no overlay", {"surface_every": 0, "draw": False}),
            ("first frame only, mono tracking", {"surface_every": 0, "stereo_tracking": False}),
            ("background, continuous", {"surface_every": 1, "surface_async": True}),
            ("background, continuous, half-res stereo",
             {"surface_every": 1, "surface_async": True, "stereo": half}),
            ("background, every 10th frame", {"surface_every": 10, "surface_async": True}),
            ("every 10th frame, 1 OpenCV thread", {"surface_every": 10, "threads": 1}),
            ("first frame only, 1 OpenCV thread", {"surface_every": 0, "threads": 1}),
            ("background, every 10th, 1 OpenCV thread",
             {"surface_every": 10, "surface_async": True, "threads": 1}))
    for label, kwargs in rows:
        cv2.setNumThreads(int(kwargs.pop("threads", 2)))
        pipe = ArPipeline(scene.rig, design, PipelineConfig(**kwargs), CountModel())
        updates, errors = 0, []
        lat = {s: 0.0 for s in STAGES}
        det = 0
        t0 = time.perf_counter()
        first = 0.0
        for i, f in enumerate(frames):
            before = pipe.surface
            o = pipe.process(f.left.rgb, f.right.rgb, i / 25.0, int(counts[i]), 0.04)
            updates += pipe.surface is not before
            if i == 0:
                first = time.perf_counter() - t0
            det += o.track.detected
            if o.sensing is not None and o.sensing.found:
                errors.append(float(np.linalg.norm(o.sensing.point_mm
                                                   - f.truth.intersection_mm)))
            for s in STAGES:
                lat[s] += o.latency_s[s]
        total = time.perf_counter() - t0
        pipe.finish()
        cells = " | ".join(f"{1000 * lat[s] / N_FRAMES:>8.1f}" for s in STAGES)
        steady = (N_FRAMES - 1) / (total - first)  # without the first frame's set-up
        print(f"{label:<46} | {cells} | {1000 * total / N_FRAMES:>7.1f} | "
              f"{N_FRAMES / total:>8.1f} | {steady:>6.1f} | {updates:>8} | "
              f"{np.nanmedian(errors) if errors else np.nan:>6.2f} mm | {det}/{N_FRAMES}")


if __name__ == "__main__":
    main()
