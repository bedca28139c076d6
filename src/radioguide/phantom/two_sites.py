"""Two scan sites on the phantom, the camera panning between them (issue 25 §2).

The camera looks at site A, pans ``pan_mm`` across the tissue to site B and back to A; the
probe scans about each site while the camera rests there (hidden while it pans) over a
source under each. The pipeline runs with ``camera_moves``: every frame is registered to the
reference view and its keyframes, and each keyframe that shows new tissue adds a patch to the
map (:class:`~radioguide.gamma.mosaic.GammaMosaic`). Figures, against the phantom's truth:

- each source's surface point to the nearest final hot spot, mm;
- the registration's error at the sensing point: where the estimated ``T_ref_cam`` puts the
  true sensing point against where the true camera pose puts it, mm, over every frame with a
  sensing point (median, p90, max);
- the loop: back at site A, where the registration draws site A's hot spot (as it was found
  before the pan) against where the true camera pose puts it, mm (median, max);
- at site B, where the view draws the final hot spot nearest B's source (with the estimated
  registration) against the true surface point above the source (with the true camera pose),
  mm: what the surgeon sees, in which the drift of B's registration and of its patch cancel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.counts import CountModel
from radioguide.geometry.se3 import apply_transform, invert_transform, look_at, make_transform
from radioguide.marker.design import MarkerDesign
from radioguide.phantom.demo import RenderedFrames
from radioguide.phantom.scan import measure_background, scan_counts, sources_in_camera
from radioguide.runtime import (
    ArPipeline,
    Frame,
    FrameCountsSource,
    FrameOutput,
    OutputList,
    PipelineConfig,
    run_session,
)
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig
from radioguide.sim.motion import probe_pose
from radioguide.sim.render import FramePose
from radioguide.sim.sources import GammaSource

__all__ = ["TwoSiteConfig", "TwoSiteResult", "TwoSiteSession", "run_two_sites",
           "two_site_poses", "two_site_session"]

_HIDDEN = make_transform(np.eye(3), np.array([0.0, 0.0, 2000.0]))  # the probe out of view


@dataclass(frozen=True)
class TwoSiteConfig:
    """The two-site session.

    Attributes:
        seed: Scene seed.
        width: Image width, px.
        height: Image height, px.
        fps: Frame rate.
        pan_mm: Distance between the sites, mm.
        scan_frames: Frames of each scan.
        pan_frames: Frames of each pan.
        return_frames: Frames back at site A after the return.
        camera_distance_mm: Camera to site, mm.
        probe_tilt_deg: The probe's axis from the tissue normal, degrees.
        scan_half_mm: Half-size (x, y) of each site's Lissajous scan, mm.
        source_depth_mm: Depth of each site's source, mm.
        activity_mbq: Activity of each source, MBq.
        grow_map: The pipeline's ``grow_map`` (False: the reference view's map alone, the
            baseline).
    """

    seed: int = 0
    width: int = 480
    height: int = 384
    fps: float = 25.0
    pan_mm: float = 150.0
    scan_frames: int = 100
    pan_frames: int = 120
    return_frames: int = 30
    camera_distance_mm: float = 110.0
    probe_tilt_deg: float = 30.0
    scan_half_mm: tuple[float, float] = (15.0, 10.0)
    source_depth_mm: float = 5.0
    activity_mbq: float = 2.0
    grow_map: bool = True


@dataclass
class TwoSiteResult:
    """Figures of a two-site session (see the module docstring), mm.

    Attributes:
        source_errors_mm: Per source (A, B), its surface point to the nearest hot spot.
        registration_mm: Registration error at the sensing point, per frame that had one.
        loop_mm: Site A's hot spot drawn back at A against the truth, per return frame.
        drawn_b_mm: Site B's final hot spot as drawn at B against its source's surface
            point, per frame of B's scan.
        n_patches: The map's patches at the end.
        processed: Frames processed.
    """

    source_errors_mm: list[float]
    registration_mm: NDArray[np.float64]
    loop_mm: NDArray[np.float64]
    drawn_b_mm: NDArray[np.float64]
    n_patches: int
    processed: int
    outputs: list[FrameOutput] = field(default_factory=list)


def _smooth(x: float) -> float:
    return x * x * (3.0 - 2.0 * x)


def two_site_poses(scene: Scene, cfg: TwoSiteConfig
                   ) -> tuple[list[FramePose], NDArray[np.float64], list[tuple[str, int, int]]]:
    """The session's poses, the two sites (2, 3) in the tissue frame, and its segments.

    Segments are ``(name, first frame, end frame)``: scan A, pan, scan B, pan back, return.
    """
    surf = scene.surface
    x0, x1, y0, y1 = surf.extent_mm
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    sites = np.array([[cx + s * 0.5 * cfg.pan_mm, cy, 0.0] for s in (-1.0, 1.0)])
    sites[:, 2] = [float(surf.height(x, y)) for x, y in sites[:, :2]]
    scale = cfg.camera_distance_mm / math.hypot(70.0, 130.0)
    eyes = sites + np.array([0.0, -70.0 * scale, 130.0 * scale])
    looks = sites + np.array([0.0, 0.0, 15.0])
    up = np.array([0.0, 1.0, 0.0])
    rng = np.random.default_rng([cfg.seed, 11])
    phase = rng.uniform(0, 2 * np.pi, 2)
    tilt = math.radians(cfg.probe_tilt_deg)

    def probe(site: int, k: int, n: int) -> NDArray[np.float64]:
        w = 2 * np.pi / max(n, 1)
        x = sites[site, 0] + cfg.scan_half_mm[0] * math.sin(w * k)
        y = sites[site, 1] + cfg.scan_half_mm[1] * math.sin(1.5 * w * k + phase[site])
        target = np.array([x, y, float(surf.height(x, y))])
        n_vec = np.asarray(surf.normal(x, y), np.float64)
        view = looks[site] - eyes[site]
        lean = np.cross(view, n_vec)  # across the line of sight: the camera sees the side
        lean = lean - (lean @ n_vec) * n_vec
        axis = -(math.cos(tilt) * n_vec + math.sin(tilt) * lean / np.linalg.norm(lean))
        return probe_pose(axis, target - 25.0 * axis, 0.0)

    poses: list[FramePose] = []
    segments: list[tuple[str, int, int]] = []

    def add(name: str, n: int, eye_of, probe_of) -> None:  # noqa: ANN001 - local helpers
        start = len(poses)
        for k in range(n):
            eye, look = eye_of(k)
            poses.append(FramePose(look_at(eye, look, up), probe_of(k), len(poses) / cfg.fps))
        segments.append((name, start, len(poses)))

    def still(site: int):  # noqa: ANN202
        return lambda k: (eyes[site], looks[site])

    def pan(a: int, b: int, n: int):  # noqa: ANN202
        def at(k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            s = _smooth((k + 1) / n)
            return eyes[a] + s * (eyes[b] - eyes[a]), looks[a] + s * (looks[b] - looks[a])
        return at

    add("scan A", cfg.scan_frames, still(0), lambda k: probe(0, k, cfg.scan_frames))
    add("pan to B", cfg.pan_frames, pan(0, 1, cfg.pan_frames), lambda k: _HIDDEN)
    add("scan B", cfg.scan_frames, still(1), lambda k: probe(1, k, cfg.scan_frames))
    add("pan to A", cfg.pan_frames, pan(1, 0, cfg.pan_frames), lambda k: _HIDDEN)
    add("return to A", cfg.return_frames, still(0),
        lambda k: probe(0, k + cfg.scan_frames // 3, cfg.scan_frames))
    return poses, sites, segments


class _Registrations(OutputList):
    """Keeps each frame's output and the pipeline's ``T_ref_cam`` after it."""

    def __init__(self, pipeline: ArPipeline) -> None:
        super().__init__()
        self.pipeline = pipeline
        self.T_ref_cam: list[NDArray[np.float64] | None] = []

    def write(self, frame: Frame, output: FrameOutput) -> None:
        super().write(frame, output)
        T = self.pipeline.T_ref_cam
        self.T_ref_cam.append(None if T is None else T.copy())


def _drawn_apart(kept: _Registrations, poses: list[FramePose], T_cam0_tissue: NDArray,
                 frames: range, drawn_mm: NDArray, true_mm: NDArray) -> NDArray[np.float64]:
    """Per registered frame, how far a drawn map point lies from where it should, mm.

    The map point is drawn with the estimated registration, the true one with the true
    camera pose; both points are in the first camera's frame (the map's tissue frame).
    """
    out = []
    for k in frames:
        T_est = kept.T_ref_cam[k] if k < len(kept.T_ref_cam) else None
        if T_est is None:
            continue
        T_true = T_cam0_tissue @ poses[k].T_tissue_cam
        drawn = apply_transform(invert_transform(T_est), drawn_mm)
        truth = apply_transform(invert_transform(T_true), true_mm)
        out.append(float(np.linalg.norm(drawn - truth)))
    return np.array(out)


class TwoSiteSession(NamedTuple):
    """The session's scene, poses and counts (:func:`two_site_session`).

    Attributes:
        scene: The phantom with a source under each site.
        poses: Every frame's poses (tissue frame).
        segments: ``(name, first frame, end frame)`` of each part (:func:`two_site_poses`).
        T_cam0_tissue: (4, 4) the tissue frame to the first camera's.
        above: (2, 3) the surface point straight above each source, first camera's frame.
        background_cps: The background reading (10 s).
        counts: (frames,) each frame's reading.
    """

    scene: Scene
    poses: list[FramePose]
    segments: list[tuple[str, int, int]]
    T_cam0_tissue: NDArray[np.float64]
    above: NDArray[np.float64]
    background_cps: float
    counts: NDArray[np.int64]


def two_site_session(cfg: TwoSiteConfig, model: CountModel) -> TwoSiteSession:
    """The scene, its sources, the poses, a background reading and the counts (no rendering)."""
    scene = Scene(SceneConfig(seed=cfg.seed, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=cfg.width,
                                                            height=cfg.height)))
    poses, sites, segments = two_site_poses(scene, cfg)
    scene.sources = [GammaSource((float(x), float(y), float(z) - cfg.source_depth_mm),
                                 cfg.source_depth_mm, 2.0, cfg.activity_mbq)
                     for x, y, z in sites]
    T_cam0_tissue = invert_transform(poses[0].T_tissue_cam)
    sources_cam, above = sources_in_camera(scene, T_cam0_tissue)
    rng = np.random.default_rng([cfg.seed, 12])
    background = measure_background(scene, T_cam0_tissue, sources_cam, model, 10.0, rng)
    counts = scan_counts(poses, T_cam0_tissue, sources_cam, model, 1.0 / cfg.fps, rng)
    return TwoSiteSession(scene, poses, segments, T_cam0_tissue, above, background, counts)


def run_two_sites(cfg: TwoSiteConfig | None = None) -> TwoSiteResult:
    """Render the session, run the pipeline on it and measure it against the truth."""
    cfg = cfg or TwoSiteConfig()
    model = CountModel()
    scene, poses, segments, T_cam0_tissue, above, background, counts = two_site_session(
        cfg, model)
    dwell = 1.0 / cfg.fps
    pipeline = ArPipeline(scene.rig, MarkerDesign.for_working_range(),
                          PipelineConfig(camera_moves=True, grow_map=cfg.grow_map,
                                         background_cps=background), model)
    frames = RenderedFrames(Renderer(scene), poses, cfg.fps)
    kept = _Registrations(pipeline)
    stats = run_session(frames, pipeline, [kept],
                        FrameCountsSource(counts, np.full(len(poses), dwell)))
    hot = pipeline.hot_spots
    errors = [min((float(np.linalg.norm(h.position_mm - p)) for h in hot), default=math.inf)
              for p in above]
    # the registration at the sensing point: estimated against true T_ref_cam
    reg = []
    for k, (T_est, out) in enumerate(zip(kept.T_ref_cam, kept.outputs, strict=True)):
        if T_est is None or out.sensing is None or not out.sensing.found:
            continue
        T_true = T_cam0_tissue @ poses[k].T_tissue_cam
        p = np.asarray(frames.true_mm[k], np.float64)
        if not np.all(np.isfinite(p)):
            continue
        reg.append(float(np.linalg.norm(apply_transform(T_est, p) - apply_transform(T_true, p))))
    # the loop: site A's hot spot as found before the pan, drawn back at A
    spots_a = kept.outputs[segments[0][2] - 1].hot_spots
    loop = np.zeros(0)
    if spots_a:
        near_a = min(spots_a, key=lambda h: float(np.linalg.norm(h.position_mm - above[0])))
        loop = _drawn_apart(kept, poses, T_cam0_tissue, range(*segments[-1][1:]),
                            near_a.position_mm, near_a.position_mm)
    # site B's final hot spot as the view draws it there, against its source's surface point
    drawn_b = np.zeros(0)
    if hot:
        near_b = min(hot, key=lambda h: float(np.linalg.norm(h.position_mm - above[1])))
        drawn_b = _drawn_apart(kept, poses, T_cam0_tissue, range(*segments[2][1:]),
                               near_b.position_mm, above[1])
    mosaic = pipeline.mosaic
    patches = len(mosaic.patches) if mosaic is not None else int(pipeline.gamma_map is not None)
    return TwoSiteResult(errors, np.array(reg), loop, drawn_b, patches, stats.processed,
                         kept.outputs)
