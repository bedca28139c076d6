"""Write phantom datasets: presets, the native layout, resuming an interrupted run.

Native layout (``docs/datasets.md``)::

    DIR/scene.json                 request, scene configuration, gamma sources, layout version
    DIR/calibration.yaml           the stereo rig (OpenCV FileStorage, SCARED keys)
    DIR/{left,right}/rgb/ID.png    laparoscope light on, laser off
    DIR/{left,right}/depth/ID.npy  float32 z in mm, 0 where nothing
    DIR/{left,right}/tool_mask/ID.png, probe_mask/ID.png   0 / 255
    DIR/{left,right}/laser_on/ID.png, laser_off/ID.png     light off (laser presets)
    DIR/{left,right}/sl/ID/NAME.png                          structured light (if asked)
    DIR/gt/ID.json                 the frame's ground truth, written last
    DIR/gt.jsonl                   all frames' ground truth, one line each, when complete

Every file is written atomically and a frame counts as done only once ``gt/ID.json`` exists,
so an interrupted run leaves no frame that looks complete, and the same command resumes it.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

import radioguide
from radioguide.errors import ConfigError, DataError
from radioguide.geometry.stereo import save_stereo_calibration
from radioguide.sim.motion import (
    PoseRanges,
    random_poses,
    rotation_stage_poses,
    sweep_trajectory,
)
from radioguide.sim.render import FramePose, RenderedFrame, Renderer
from radioguide.sim.scene import Scene, SceneConfig
from radioguide.utils.atomic import atomic_path
from radioguide.utils.jsonio import dumps_clean, write_json_atomic

__all__ = ["PRESETS", "DatasetRequest", "frame_id", "prepare_output", "write_dataset"]

LAYOUT_VERSION = 1
PRESETS = ("tracking", "jerry", "coffbee", "session")
OWNED_NAMES = ("scene.json", "calibration.yaml", "left", "right", "gt", "gt.jsonl", "camera0",
               "camera1", "laserptGT", "line_annotation_sample", "depthGT", "train.txt",
               "val.txt", "test.txt")


def frame_id(index: int) -> str:
    """The file stem of frame ``index`` (``00123``)."""
    return f"{index:05d}"


@dataclass(frozen=True)
class DatasetRequest:
    """What to generate.

    Attributes:
        preset: One of :data:`PRESETS`.
        frames: Number of frames (> 0).
        seed: Master seed (scene and poses).
        scene: Scene configuration; the preset fixes the probe variant.
        structured_light: Also render the structured-light pattern stack per frame.
        ranges: Working ranges of the random poses (``tracking``; None = defaults).
        stage_steps: ``jerry`` / ``coffbee``: rotation-stage positions per camera-probe
            set-up (thesis: 10 x 36 deg); fewer gives more distinct set-ups per frame count.
        probe: Probe variant, ``plain`` or ``marker``; None = the preset's (``plain`` for
            ``jerry`` / ``coffbee``: the thesis's laser probe; ``marker`` lets the geometric
            method run on the same poses).
    """

    preset: str
    frames: int
    seed: int = 0
    scene: SceneConfig | None = None
    structured_light: bool = False
    ranges: PoseRanges | None = None
    stage_steps: int = 10
    probe: str | None = None

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ConfigError(f"unknown preset {self.preset!r}; choose from {', '.join(PRESETS)}")
        if self.frames <= 0:
            raise ConfigError(f"--frames must be positive, got {self.frames}")
        if self.stage_steps < 1:
            raise ConfigError(f"--stage-steps must be positive, got {self.stage_steps}")
        if self.probe not in (None, "plain", "marker"):
            raise ConfigError(f"probe must be 'plain' or 'marker', got {self.probe!r}")

    @property
    def laser(self) -> bool:
        """Whether the preset captures the light-off laser images."""
        return self.preset in ("jerry", "coffbee")

    def scene_config(self) -> SceneConfig:
        """The scene configuration with the preset's probe variant and the request's seed."""
        base = self.scene or SceneConfig()
        variant = self.probe or ("marker" if self.preset in ("tracking", "session") else "plain")
        return replace(base, seed=self.seed, probe_variant=variant)

    def to_dict(self) -> dict[str, Any]:
        """JSON form, compared on resume."""
        out = {"preset": self.preset, "frames": self.frames, "seed": self.seed,
               "structured_light": self.structured_light,
               "ranges": asdict(self.ranges) if self.ranges is not None else None,
               "scene": self.scene_config().to_dict()}
        if self.laser:
            out["stage_steps"] = self.stage_steps
        return out


def prepare_output(out: Path, request: DatasetRequest, overwrite: bool) -> bool:
    """Check the output folder; returns True when resuming a matching, unfinished dataset.

    Raises:
        DataError: If the folder is not empty and neither a resumable dataset of the same
            request nor allowed to be overwritten, or is a file.
    """
    if out.exists() and not out.is_dir():
        raise DataError(f"{out}: exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        return False
    meta = out / "scene.json"
    if overwrite:
        for name in OWNED_NAMES:
            p = out / name
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
        return False
    if meta.is_file():
        try:
            previous = json.loads(meta.read_text())["request"]
        except (json.JSONDecodeError, KeyError) as exc:
            raise DataError(f"{meta}: unreadable dataset metadata; use --overwrite") from exc
        if previous == json.loads(dumps_clean(request.to_dict())):
            return True
        raise DataError(f"{out}: holds a different dataset; use --overwrite to replace it")
    raise DataError(f"{out}: folder is not empty; use --overwrite to write into it anyway")


def make_poses(scene: Scene, request: DatasetRequest) -> list[FramePose]:
    """The preset's camera/probe poses (deterministic in the seed)."""
    rng = np.random.default_rng(np.random.SeedSequence([request.seed, 1]))
    if request.preset == "tracking":
        return random_poses(scene, request.frames, rng, request.ranges)
    if request.preset in ("jerry", "coffbee"):
        setups = -(-request.frames // request.stage_steps)
        return rotation_stage_poses(scene, setups, rng, steps=request.stage_steps,
                                    step_deg=360.0 / request.stage_steps)[: request.frames]
    return sweep_trajectory(scene, request.frames, rng)


def _write_png(path: Path, rgb: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), rgb[..., ::-1] if rgb.ndim == 3 else rgb):
            raise DataError(f"{path}: cannot write image")


def _write_npy(path: Path, array: np.ndarray) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.save(fh, array)


def write_frame(out: Path, index: int, frame: RenderedFrame, sl: dict | None = None) -> None:
    """Write one frame's files, ground truth last."""
    fid = frame_id(index)
    for name, view in (("left", frame.left), ("right", frame.right)):
        d = out / name
        _write_png(d / "rgb" / f"{fid}.png", view.rgb)
        _write_npy(d / "depth" / f"{fid}.npy", view.depth)
        _write_png(d / "tool_mask" / f"{fid}.png", view.tool_mask.astype(np.uint8) * 255)
        _write_png(d / "probe_mask" / f"{fid}.png", view.probe_mask.astype(np.uint8) * 255)
        if view.laser_on is not None and view.laser_off is not None:
            _write_png(d / "laser_on" / f"{fid}.png", view.laser_on)
            _write_png(d / "laser_off" / f"{fid}.png", view.laser_off)
        if sl is not None:
            for pname, img in sl[name].images.items():
                _write_png(d / "sl" / fid / f"{pname}.png", img)
    truth = {"frame": index, "id": fid, "time_s": frame.time_s, **frame.truth.to_dict()}
    write_json_atomic(out / "gt" / f"{fid}.json", truth)


def write_dataset(request: DatasetRequest, out: str | Path, overwrite: bool = False,
                  progress: Callable[[int, int], None] | None = None) -> Path:
    """Generate a dataset (resuming a matching unfinished one).

    Args:
        request: What to generate.
        out: Output folder.
        overwrite: Replace an existing dataset or write into a non-empty folder.
        progress: Called as ``progress(done, total)`` after every frame.

    Returns:
        The output folder.
    """
    out = Path(out)
    resume = prepare_output(out, request, overwrite)
    scene = Scene(request.scene_config())
    poses = make_poses(scene, request)
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        meta = {"radioguide_version": radioguide.__version__, "layout_version": LAYOUT_VERSION,
                "request": request.to_dict(),
                "sources": [s.to_dict() for s in scene.sources],
                "units": {"length": "mm", "time": "s", "depth": "z along the optical axis"}}
        save_stereo_calibration(scene.rig, out / "calibration.yaml")
        write_json_atomic(out / "scene.json", meta)
    renderer = Renderer(scene)
    previous: FramePose | None = None
    for i, pose in enumerate(poses):
        if not (out / "gt" / f"{frame_id(i)}.json").is_file():
            blur_from = previous if request.preset == "session" else None
            frame = renderer.render_frame(pose, seed=_frame_seed(request.seed, i),
                                          laser=request.laser, previous=blur_from)
            sl = None
            if request.structured_light:
                from radioguide.sim.structured_light import render_structured_light

                sl = render_structured_light(renderer, pose, _frame_seed(request.seed, i))
            write_frame(out, i, frame, sl)
        previous = pose
        if progress is not None:
            progress(i + 1, len(poses))
    lines = [json.dumps(json.loads((out / "gt" / f"{frame_id(i)}.json").read_text()))
             for i in range(len(poses))]
    with atomic_path(out / "gt.jsonl") as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    if request.preset in ("jerry", "coffbee"):
        from radioguide.sim.export import export_jerry

        export_jerry(out, with_depth=request.preset == "coffbee", setup_size=request.stage_steps)
    return out


def _frame_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, 2, index]).generate_state(1)[0])
