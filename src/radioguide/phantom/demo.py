"""The built-in demo: a scanning session on the phantom with hidden sources, end to end.

The phantom renders a stereo laparoscope (still, or drifting slowly) watching the marked
probe sweep over the tissue; two 99mTc sources sit under the sweep, at different depths.
Counts are simulated from the true probe pose with the count model (Poisson, one reading per
frame). After the sweep the simulated surgeon returns to where the count rate was highest, as
a probe's sound leads one to (:func:`~radioguide.phantom.scan.count_guided_revisits`), and
circles each place (:func:`plan_session`). The pipeline only sees the images and the counts;
the truth is used to score it afterwards.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.counts import CountModel
from radioguide.geometry.se3 import invert_transform
from radioguide.marker.design import MarkerDesign
from radioguide.phantom.scan import (
    count_guided_revisits,
    measure_background,
    place_sources,
    scan_counts,
    scatter_sources,
    sources_in_camera,
)
from radioguide.runtime import (
    ArPipeline,
    Frame,
    FrameCountsSource,
    FrameOutput,
    OutputList,
    OutputSink,
    PipelineConfig,
    VideoSink,
    run_session,
)
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory
from radioguide.sim.render import FramePose

__all__ = ["DemoConfig", "DemoResult", "RenderedFrames", "ScanSession", "input_video_sinks",
           "plan_session", "run_demo", "write_session_inputs"]


@dataclass(frozen=True)
class DemoConfig:
    """Demo settings.

    Attributes:
        frames: Video frames of the sweep (the revisits add theirs).
        fps: Frame rate.
        width: Image width, px.
        height: Image height, px.
        seed: Random seed (scene, sweep, counts).
        source_depths_mm: Depths of the hidden sources.
        source_activity_mbq: Their activity.
        camera_motion_mm: Amplitude of a slow camera drift (0: still); the pipeline then
            registers every frame to the first.
        camera_distance_mm: Camera to the scanned patch, mm (from 100 mm the probe, leaning 40
            degrees, left the image at the sweep's edge on 2 of 8 seeds: 10-13 % of the frames).
        fulcrum_mm: The probe's axis pivots about a point this far behind the patch (the
            trocar's fulcrum effect), so it looks at the tissue from changing directions.
        probe_tilt_deg: The probe's lean from the tissue normal (None: the sweep's own, 60-70
            degrees). 40 is the largest lean of the working poses (``PoseRanges``); the
            hot spots of a sweep leaning 60-70 degrees sat up to 10 mm from their sources
            (``bench/hot_spots.py``).
        revisits: After the sweep the probe returns to up to this many places where its count
            rate was highest (:func:`count_guided_revisits`) and circles each
            (``sweep_trajectory``'s ``revisit_xy``; 0: the sweep alone).
        revisit_frames: Frames of each revisit's circling (a three-petal rose of 10 mm).
        sources_anywhere: The sources anywhere in the swept patch
            (:func:`~radioguide.phantom.scan.scatter_sources`), not where the sweep passes
            most often.
        background_s: Before the scan the probe counts this long over normal tissue (the
            background reading of gamma-probe practice; :func:`measure_background`), and the
            map takes that rate as its background. 0: the map estimates the background from
            the scan itself.
    """

    frames: int = 200
    fps: float = 25.0
    width: int = 640
    height: int = 512
    seed: int = 0
    source_depths_mm: tuple[float, ...] = (5.0, 10.0)
    source_activity_mbq: float = 2.0
    camera_motion_mm: float = 0.0
    camera_distance_mm: float = 115.0
    fulcrum_mm: float | None = None
    probe_tilt_deg: float | None = 40.0
    background_s: float = 10.0
    revisits: int = 2
    revisit_frames: int = 75
    sources_anywhere: bool = False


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
        background_cps: The background reading before the scan, cps (None: not taken).
        sweep_frames: Frames of the sweep; the ones after it are the revisits'.
        session: The planned session (scene, poses, counts, sources).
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
    background_cps: float | None = None
    sweep_frames: int = 0
    session: ScanSession | None = None


@dataclass(frozen=True)
class ScanSession:
    """A planned session: the scene with its sources, the poses and the counts of each frame.

    Attributes:
        scene: The phantom, its sources placed.
        poses: The sweep's poses, then the revisits'.
        counts: (len(poses),) one reading per frame, from the true poses.
        above_mm: (S, 3) the surface points straight above the sources, first camera's
            frame, mm.
        background_cps: The background reading before the scan, cps (None: not taken).
        sources_mm: (S, 3) the sources, first camera's frame, mm.
    """

    scene: Scene
    poses: list[FramePose]
    counts: NDArray[np.int64]
    above_mm: NDArray[np.float64]
    background_cps: float | None
    sources_mm: NDArray[np.float64] | None = None


def plan_session(cfg: DemoConfig, model: CountModel | None = None) -> ScanSession:
    """The demo's session without its images: sources, background reading, sweep, revisits.

    The sweep comes first; the sources are placed where it passes most often (or anywhere in
    the swept patch, ``cfg.sources_anywhere``); the background
    reading and the sweep's counts are drawn; the places the sweep counted highest are
    revisited (``cfg.revisits``) and their counts drawn. The same seed gives the same sweep,
    with or without revisits after it.

    Args:
        cfg: The demo's settings (the scene's camera among them: the demo renders it).
        model: The probe's count model (default: ``CountModel()``).

    Returns:
        The session.
    """
    model = model or CountModel()
    scene = Scene(SceneConfig(seed=cfg.seed, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=cfg.width, height=cfg.height)))
    dwell = 1.0 / cfg.fps

    def scan(revisit_xy: NDArray[np.float64] | None = None) -> list[FramePose]:
        return sweep_trajectory(scene, cfg.frames, np.random.default_rng([cfg.seed, 5]),
                                fps=cfg.fps, camera_motion_mm=cfg.camera_motion_mm,
                                camera_distance_mm=cfg.camera_distance_mm,
                                fulcrum_mm=cfg.fulcrum_mm, probe_tilt_deg=cfg.probe_tilt_deg,
                                revisit_xy=[] if revisit_xy is None else
                                [(float(x), float(y)) for x, y in revisit_xy],
                                revisit_frames=cfg.revisit_frames)

    poses = scan()
    aimed = np.array([p.T_tissue_probe[:3, 3] + 25.0 * p.T_tissue_probe[:3, 2] for p in poses])
    if cfg.sources_anywhere:
        scene.sources = scatter_sources(scene, aimed, cfg.source_depths_mm,
                                        cfg.source_activity_mbq,
                                        np.random.default_rng([cfg.seed, 8]))
    else:
        scene.sources = place_sources(scene, aimed, cfg.source_depths_mm,
                                      cfg.source_activity_mbq)
    T_cam_tissue = invert_transform(poses[0].T_tissue_cam)
    sources_cam, above = sources_in_camera(scene, T_cam_tissue)
    rng = np.random.default_rng([cfg.seed, 6])
    background = (measure_background(scene, T_cam_tissue, sources_cam, model, cfg.background_s,
                                     rng) if cfg.background_s > 0 else None)
    counts = scan_counts(poses, T_cam_tissue, sources_cam, model, dwell, rng)
    if cfg.revisits > 0:
        places = count_guided_revisits(aimed[:, :2], counts, dwell, background, cfg.revisits)
        poses = scan(places)
        counts = np.concatenate([counts, scan_counts(poses[len(counts):], T_cam_tissue,
                                                     sources_cam, model, dwell, rng,
                                                     first=len(counts))])
    return ScanSession(scene, poses, counts, above, background,
                       np.array([s.position_mm for s in sources_cam]).reshape(-1, 3))


class RenderedFrames:
    """The phantom's frames of a planned session, rendered one by one, with their truth.

    A session's frame source (:class:`radioguide.runtime.FrameSource`).

    Args:
        renderer: The phantom's renderer.
        poses: The probe (and camera) pose of each frame.
        fps: Frame rate.

    Attributes:
        true_px: (F, 2) true sensing-point pixels, left image (NaN when not visible).
        true_mm: (F, 3) true sensing points, camera frame, mm.
        render_s: Seconds spent rendering.
        first: The first left frame (None before it is rendered).
    """

    def __init__(self, renderer: Renderer, poses: list[FramePose], fps: float) -> None:
        self.renderer, self.poses, self.fps = renderer, poses, fps
        cam = renderer.scene.rig.left
        self.size = (cam.width, cam.height)
        self.end_reason = "the session ended"
        self.true_px = np.full((len(poses), 2), np.nan)
        self.true_mm = np.full((len(poses), 3), np.nan)
        self.render_s = 0.0
        self.first: NDArray[np.uint8] | None = None

    def __iter__(self) -> Iterator[Frame]:
        for i, pose in enumerate(self.poses):
            t0 = time.perf_counter()
            frame = self.renderer.render_frame(pose, seed=i)
            self.render_s += time.perf_counter() - t0
            truth = frame.truth
            if truth.intersection_visible["left"]:
                self.true_px[i] = truth.intersection_px["left"]
                self.true_mm[i] = truth.intersection_mm
            if self.first is None:
                self.first = frame.left.rgb
            yield Frame(i, i * (1.0 / self.fps), frame.left.rgb, frame.right.rgb)

    def annotate(self, frame: Frame, output: FrameOutput) -> None:
        """Nothing to add."""


def run_demo(config: DemoConfig | None = None,
             progress: Callable[[int, int], None] | None = None,
             sinks: Sequence[OutputSink] = ()) -> DemoResult:
    """Simulate the session and run the pipeline on it.

    Args:
        config: Demo settings.
        progress: Called with ``(done, total)`` after each frame.
        sinks: Further outputs of the session (e.g. the input videos, as
            :func:`write_session_inputs` wants them).

    Returns:
        The outputs and the truth.

    Raises:
        KeyboardInterrupt: If Ctrl-C ended the session (the sinks' files are kept).
    """
    cfg = config or DemoConfig()
    model = CountModel()
    session = plan_session(cfg, model)
    scene, poses, counts = session.scene, session.poses, session.counts
    dwell = 1.0 / cfg.fps
    pipeline = ArPipeline(scene.rig, MarkerDesign.for_working_range(),
                          PipelineConfig(camera_moves=cfg.camera_motion_mm > 0,
                                         background_cps=session.background_cps), model)
    frames = RenderedFrames(Renderer(scene), poses, cfg.fps)
    kept = OutputList()
    stats = run_session(frames, pipeline, [kept, *sinks],
                        FrameCountsSource(counts, np.full(len(poses), dwell)),
                        progress=None if progress is None
                        else lambda done: progress(done, len(poses)))
    if stats.interrupted:  # a demo cut short is no demo (and may not have a first frame)
        raise KeyboardInterrupt
    assert frames.first is not None
    return DemoResult(kept.outputs, frames.first, frames.true_px, frames.true_mm,
                      session.above_mm, np.array(cfg.source_depths_mm, dtype=np.float64),
                      pipeline, stats.process_s, frames.render_s, session.background_cps,
                      cfg.frames, session)


def input_video_sinks(cfg: DemoConfig, out: str | Path) -> list[OutputSink]:
    """The sinks that write the session's raw ``left.mp4`` and ``right.mp4`` into ``out``."""
    size, folder = (cfg.width, cfg.height), Path(out)
    return [VideoSink(folder / "left.mp4", cfg.fps, size, "left"),
            VideoSink(folder / "right.mp4", cfg.fps, size, "right")]


def write_session_inputs(result: DemoResult, out: str | Path) -> list[Path]:
    """What ``radioguide run`` needs to redo the demo from files, beside its videos.

    ``calibration.yaml``, ``marker/marker.json`` (and the marker's printable files),
    ``counts.csv`` (``time_s, counts, dwell_s``: one reading a frame, at the frame's time) and
    ``truth.json`` (the sources and the surface points above them, left camera frame of the
    first frame, mm; the background reading).

    Returns:
        The files written.
    """
    from radioguide.geometry.stereo import save_stereo_calibration
    from radioguide.marker.files import write_marker
    from radioguide.utils.atomic import write_text_atomic
    from radioguide.utils.jsonio import dumps_clean

    assert result.session is not None, "a DemoResult of run_demo"
    folder = Path(out)
    session = result.session
    save_stereo_calibration(session.scene.rig, folder / "calibration.yaml")
    marker = write_marker(MarkerDesign.for_working_range(), folder / "marker")
    rows = "".join(f"{o.time_s!r},{o.counts},{o.dwell_s!r}\n" for o in result.outputs)
    write_text_atomic(folder / "counts.csv", "time_s,counts,dwell_s\n" + rows)
    sources = session.sources_mm if session.sources_mm is not None else np.zeros((0, 3))
    truth = {"frame": "left camera of the first frame, mm",
             "sources": [{"position_mm": p, "depth_mm": float(d), "surface_above_mm": a,
                          "activity_mbq": g.activity_mbq}
                         for p, d, a, g in zip(sources, result.sources_depth_mm,
                                               result.sources_surface_mm, session.scene.sources,
                                               strict=True)],
             "background_cps": result.background_cps}
    write_text_atomic(folder / "truth.json", dumps_clean(truth, indent=2) + "\n")
    return [folder / "calibration.yaml", marker, folder / "counts.csv", folder / "truth.json"]

