"""Phantom rendering throughput: stereo frames/s with all ground truth.

Each row renders the same random working poses three ways in one run:
- ``full``: shaded, wet specular, vignetting, sensor noise, depth, masks, poses and the exact
  axis-surface intersection in both views (what ``radioguide sim dataset`` renders per frame);
- ``+laser``: the same plus the two light-off laser images per view (Jerry/Coffbee presets);
- ``baseline``: the same scene without shading effects (flat albedo, no specular, no noise).
Disk writing is not included. Run: ``.venv/bin/python bench/sim_throughput.py``.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from radioguide.sim import LaparoscopeConfig, Renderer, RenderSettings, Scene, SceneConfig
from radioguide.sim.motion import random_poses

N_POSES = 8


def _fps(renderer: Renderer, poses, laser: bool) -> float:
    renderer.render_frame(poses[0], seed=0, laser=laser)  # warm-up (JIT, caches)
    t0 = time.perf_counter()
    for i, pose in enumerate(poses):
        renderer.render_frame(pose, seed=i, laser=laser)
    return len(poses) / (time.perf_counter() - t0)


def main() -> None:
    print(f"{'resolution':>12} | {'full':>10} | {'+laser':>10} | {'baseline':>10} | full/baseline")
    print("-" * 70)
    for width, height in ((640, 512), (1280, 1024)):
        cfg = replace(SceneConfig(seed=1, probe_variant="marker"),
                      laparoscope=LaparoscopeConfig(width=width, height=height))
        scene = Scene(cfg)
        poses = random_poses(scene, N_POSES, np.random.default_rng(0))
        full = _fps(Renderer(scene), poses, laser=False)
        laser = _fps(Renderer(scene), poses, laser=True)
        flat_cfg = replace(cfg, render=RenderSettings(shading=False, specular=False,
                                                      read_noise=0.0, shot_noise=0.0,
                                                      vignetting=0.0))
        flat_scene = Scene(flat_cfg)
        base = _fps(Renderer(flat_scene), poses, laser=False)
        print(f"{width:>5} x {height:<5}| {full:7.2f} f/s | {laser:7.2f} f/s | {base:7.2f} f/s |"
              f" {full / base:5.2f}")
    print("\nstereo frames/s (both views + all ground truth), this machine's cores; "
          "target: >= 5 f/s at 1280 x 1024")


if __name__ == "__main__":
    main()
