"""Tracking speed: frames/s of the probe tracker beside OpenCV's findChessboardCornersSB.

Frames are phantom renders of the marked probe about 100 mm from the camera. For each
resolution: full-frame detection (a fresh tracker every frame, as when the probe is lost), the
fast path (tracking from the previous frame's pose: the search is limited to around it; the
sequence is played forwards and backwards so no frame jumps), and
``cv2.findChessboardCornersSB`` on the same grey frames as a reference cost; full-frame
detection again with the thesis design's tracker (no face code: no ring search) shows what the
face rings cost. OpenCV runs on one thread (``cv2.setNumThreads(1)``). Run:
``.venv/bin/python bench/tracking_speed.py``.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from radioguide.marker import MarkerDesign
from radioguide.phantom.scenarios import camera_frame_pose, pose_in_view
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig
from radioguide.tracking import ProbeTracker

N_FRAMES = 12
REPEATS = 3


def _frames(width: int, height: int) -> tuple[list[np.ndarray], Scene]:
    scene = Scene(SceneConfig(seed=2, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=width, height=height)))
    renderer = Renderer(scene)
    frames = []
    for k in range(N_FRAMES):  # a slow roll and drift: consecutive frames of a sequence
        T = camera_frame_pose(100.0 + 2 * k, roll=0.3 + 0.05 * k, pitch=0.2 + 0.02 * k,
                              yaw=0.1, offset=(0.5 * k, 0.0))
        frames.append(renderer.render_frame(pose_in_view(scene, T), seed=k).left.rgb)
    return frames, scene


def _rate(fn, frames) -> float:
    best = 0.0
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for f in frames:
            fn(f)
        best = max(best, len(frames) / (time.perf_counter() - t0))
    return best


def main() -> None:
    cv2.setNumThreads(1)
    design = MarkerDesign.for_working_range()
    plain = MarkerDesign.for_working_range(face_code=False)
    print(f"{'resolution':>12} | {'full frame':>11} | {'thesis design':>13} | {'fast path':>11} | "
          f"{'findChessboardCornersSB':>24} | detected")
    print("-" * 98)
    for width, height in ((1280, 720), (1920, 1080)):
        frames, scene = _frames(width, height)
        cam = scene.rig.left
        full = _rate(lambda f, cam=cam: ProbeTracker(cam, design).process(f), frames)
        thesis = _rate(lambda f, cam=cam: ProbeTracker(cam, plain).process(f), frames)
        tracker = ProbeTracker(cam, design)
        tracker.process(frames[0])
        # forwards then backwards: every frame follows a neighbour, also across repeats
        fast = _rate(tracker.process, frames + frames[::-1])
        grays = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in frames]
        ref = _rate(lambda g: cv2.findChessboardCornersSB(g, (4, 4)), grays)
        hits = sum(ProbeTracker(cam, design).process(f).detected for f in frames)
        print(f"{width:>5} x {height:<5}| {full:7.1f} f/s | {thesis:9.1f} f/s | {fast:7.1f} f/s |"
              f" {ref:20.1f} f/s | {hits}/{len(frames)}")
    print("\none core for OpenCV; target: >= 60 f/s at 1280 x 720 in the fast path")


if __name__ == "__main__":
    main()
