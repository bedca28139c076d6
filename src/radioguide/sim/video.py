"""Render a phantom scanning session as stereo video with a JSON-lines ground-truth file.

Output folder: ``left.mp4`` and ``right.mp4`` (mp4v), ``gt.jsonl`` (one line per frame, the
same fields as a dataset's ``gt/ID.json``), ``calibration.yaml`` and ``scene.json``. Each file
is written to a temporary name and renamed when complete.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

import numpy as np

import radioguide
from radioguide.errors import ConfigError, DataError
from radioguide.geometry.stereo import save_stereo_calibration
from radioguide.sim.motion import sweep_trajectory
from radioguide.sim.render import FramePose, Renderer
from radioguide.sim.scene import Scene, SceneConfig
from radioguide.utils.atomic import atomic_path
from radioguide.utils.jsonio import dumps_clean, write_json_atomic
from radioguide.utils.video import Mp4Writer

__all__ = ["write_video"]

VIDEO_FILES = ("left.mp4", "right.mp4", "gt.jsonl")


def write_video(config: SceneConfig, out: Path, frames: int, fps: float = 25.0,
                camera_motion_mm: float = 0.0, overwrite: bool = False,
                progress: Callable[[int, int], None] | None = None) -> Path:
    """Render ``frames`` frames of a probe sweep and write the stereo video.

    Args:
        config: Scene configuration (its seed chooses the scene and the sweep).
        out: Output folder.
        frames: Number of frames (> 0).
        fps: Frame rate.
        camera_motion_mm: Amplitude of a slow camera drift, mm.
        overwrite: Replace an existing video in ``out``.
        progress: Called as ``progress(done, total)``.

    Returns:
        The output folder.
    """
    if frames <= 0:
        raise ConfigError(f"--frames must be positive, got {frames}")
    if fps <= 0:
        raise ConfigError(f"--fps must be positive, got {fps}")
    if out.exists() and not out.is_dir():
        raise DataError(f"{out}: exists and is not a folder")
    if not overwrite and any((out / name).exists() for name in VIDEO_FILES):
        raise DataError(f"{out}: already holds a video; use --overwrite to replace it")
    scene = Scene(config)
    poses = sweep_trajectory(scene, frames, np.random.default_rng([config.seed, 3]), fps=fps,
                             camera_motion_mm=camera_motion_mm)
    renderer = Renderer(scene)
    size = (config.laparoscope.width, config.laparoscope.height)
    out.mkdir(parents=True, exist_ok=True)
    with ExitStack() as stack:
        writers = {v: stack.enter_context(Mp4Writer(out / f"{v}.mp4", fps, size))
                   for v in ("left", "right")}
        gt_path = stack.enter_context(atomic_path(out / "gt.jsonl"))
        previous: FramePose | None = None
        with open(gt_path, "w", encoding="utf-8") as gt:
            for i, pose in enumerate(poses):
                frame = renderer.render_frame(pose, seed=int(np.random.SeedSequence(
                    [config.seed, 4, i]).generate_state(1)[0]), previous=previous)
                writers["left"].write(frame.left.rgb)
                writers["right"].write(frame.right.rgb)
                gt.write(dumps_clean({"frame": i, "time_s": pose.time_s,
                                      **frame.truth.to_dict()}) + "\n")
                previous = pose
                if progress is not None:
                    progress(i + 1, frames)
    save_stereo_calibration(scene.rig, out / "calibration.yaml")
    write_json_atomic(out / "scene.json", {
        "radioguide_version": radioguide.__version__, "frames": frames, "fps": fps,
        "camera_motion_mm": camera_motion_mm, "scene": config.to_dict(),
        "sources": [s.to_dict() for s in scene.sources]})
    return out
