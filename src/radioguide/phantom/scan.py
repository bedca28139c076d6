"""The simulated scanning session's pieces: sources, background reading, counts, revisits.

Used by the demo (:mod:`radioguide.phantom.demo`) and by ``bench/hot_spots.py``, which studies
the gamma map on scans without rendering them (:func:`simulate_scan_map`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from radioguide.errors import ConfigError
from radioguide.gamma.counts import CountModel, SourceInCamera
from radioguide.gamma.gamma_map import GammaMap
from radioguide.geometry.se3 import invert_transform
from radioguide.sensing.intersect import march_ray
from radioguide.sim import Renderer, Scene
from radioguide.sim.render import FramePose
from radioguide.sim.sources import GammaSource
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["count_guided_revisits", "measure_background", "place_sources", "scan_counts",
           "scatter_sources", "simulate_scan_map", "sources_in_camera"]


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


def scatter_sources(scene: Scene, targets: NDArray[np.float64], depths_mm: tuple[float, ...],
                    activity_mbq: float, rng: np.random.Generator, separation_mm: float = 35.0,
                    margin_mm: float = 8.0) -> list[GammaSource]:
    """Sources anywhere in the swept patch, at least ``separation_mm`` apart.

    Uniform over the box of the points the probe aimed at, shrunk by ``margin_mm``: unlike
    :func:`place_sources` the sweep may pass between two of its lines over a source, which
    the count-guided revisits (:func:`count_guided_revisits`) then find, or not.

    Args:
        scene: The phantom (its surface).
        targets: (N, 3) points the probe aimed at, tissue frame, mm.
        depths_mm: One source per depth below the surface, mm.
        activity_mbq: Activity of each source, MBq.
        rng: Draws the places.
        separation_mm: Least distance between sources, mm.
        margin_mm: The box's margin inside the aimed points, mm.

    Returns:
        The sources (2 mm radius), tissue frame.
    """
    lo = targets[:, :2].min(axis=0) + margin_mm
    hi = np.maximum(targets[:, :2].max(axis=0) - margin_mm, lo)
    for _ in range(1000):  # every place drawn again until all are apart
        chosen = rng.uniform(lo, hi, (len(depths_mm), 2))
        apart = np.linalg.norm(chosen[:, None] - chosen[None], axis=2)
        if np.all(apart[np.triu_indices(len(chosen), 1)] >= separation_mm):
            break
    else:
        raise ConfigError(f"no room for {len(depths_mm)} sources {separation_mm} mm apart "
                          "in the swept patch")
    return [GammaSource((float(x), float(y), float(scene.surface.height(x, y)) - depth), depth,
                        2.0, activity_mbq)
            for (x, y), depth in zip(chosen, depths_mm, strict=True)]


def measure_background(scene: Scene, T_cam_tissue: NDArray[np.float64],
                       sources: list[SourceInCamera], model: CountModel, dwell_s: float,
                       rng: np.random.Generator, distance_mm: float = 25.0) -> float:
    """A background reading: the probe held over the tissue farthest from every source.

    Gamma-probe practice measures the background over normal tissue away from the tracer
    before a scan; hot spots are then judged against it. The reading is simulated with the
    count model (the sources' tails included) and Poisson noise.

    Args:
        scene: The phantom with its sources.
        T_cam_tissue: (4, 4) tissue frame to the camera frame.
        sources: The sources in that camera frame.
        model: The probe's count model.
        dwell_s: Counting time, s.
        rng: Draws the counts.
        distance_mm: Probe tip above the tissue, along the normal, mm.

    Returns:
        The measured rate, cps.
    """
    x0, x1, y0, y1 = scene.surface.extent_mm
    xs, ys = np.meshgrid(np.linspace(x0, x1, 41), np.linspace(y0, y1, 41))
    grid = np.column_stack([xs.ravel(), ys.ravel()])
    where = np.array([s.position_mm[:2] for s in scene.sources]).reshape(-1, 2)
    clearance = (np.min(np.linalg.norm(grid[:, None] - where[None], axis=2), axis=1)
                 if len(where) else np.zeros(len(grid)))
    x, y = grid[int(np.argmax(clearance))]
    normal = np.asarray(scene.surface.normal(x, y), dtype=np.float64).reshape(3)
    point = np.array([x, y, float(scene.surface.height(x, y))])
    R, t = T_cam_tissue[:3, :3], T_cam_tissue[:3, 3]
    tip = R @ (point + distance_mm * normal) + t
    rate = model.rate(tip, -(R @ normal), sources)
    return model.sample(rate, dwell_s, rng) / dwell_s


def simulate_scan_map(scene: Scene, poses: list[FramePose], model: CountModel,
                      rng: np.random.Generator, dwell_s: float = 0.04,
                      tip_noise_mm: float = 0.0, axis_noise_rad: float = 0.0,
                      counts: NDArray[np.int64] | None = None) -> GammaMap:
    """The gamma map of a scan without rendering it: one reading per pose, on the true surface.

    The surface is the tissue's true depth in the first pose's camera with the probe out of
    view (what the pipeline builds up over a session). Each pose gives one reading simulated
    from the true pose with the count model (Poisson) and the scene's sources; the map gets
    the pose with normal tracking noise and the sensing distance marched on the surface.
    Long scan protocols can be studied this way in seconds.

    Args:
        scene: The phantom with its sources.
        poses: The scan, camera still at the first pose's.
        model: The probe's count model.
        rng: Draws counts and noise.
        dwell_s: Dwell per reading, s.
        tip_noise_mm: Tracking noise of the tip, mm per axis (std).
        axis_noise_rad: Tracking noise of the axis, radians per component (std).
        counts: (len(poses),) the readings' counts when already drawn (:func:`scan_counts`;
            None: drawn here).

    Returns:
        The map, in the first pose's camera frame.
    """
    T_tissue_cam = poses[0].T_tissue_cam
    depth = Renderer(scene).tissue_depth(scene.rig.left, T_tissue_cam)
    surface = SurfaceEstimate(depth, scene.rig.left, "truth")
    T_cam_tissue = invert_transform(T_tissue_cam)
    sources, _ = sources_in_camera(scene, T_cam_tissue)
    gm = GammaMap(surface, model, tissue_mask=depth > 0)
    for i, pose in enumerate(poses):
        T = T_cam_tissue @ pose.T_tissue_probe
        tip, axis = T[:3, 3], T[:3, 2]
        n_counts = (model.sample(model.rate(tip, axis, sources, elapsed_s=i * dwell_s), dwell_s,
                                 rng) if counts is None else int(counts[i]))
        seen_tip = tip + rng.normal(0.0, tip_noise_mm, 3)
        seen_axis = axis + rng.normal(0.0, axis_noise_rad, 3)
        seen_axis /= np.linalg.norm(seen_axis)
        distance, _ = march_ray(surface, seen_tip, seen_axis, 150.0)
        if math.isfinite(distance):
            gm.add_reading(n_counts, dwell_s, seen_tip, seen_axis, distance)
    return gm


def scan_counts(poses: list[FramePose], T_cam_tissue: NDArray[np.float64],
                sources: list[SourceInCamera], model: CountModel, dwell_s: float,
                rng: np.random.Generator, first: int = 0) -> NDArray[np.int64]:
    """One Poisson reading per pose, from the true probe pose.

    Args:
        poses: The scan (tissue frame).
        T_cam_tissue: (4, 4) tissue frame to the camera frame the sources are in (the first
            pose's: a drifting camera does not move the sources).
        sources: The sources in that frame.
        model: The probe's count model.
        dwell_s: Dwell per reading, s.
        rng: Draws the counts.
        first: Frame index of the first pose (the activity decays with time).

    Returns:
        (len(poses),) counts.
    """
    out = np.zeros(len(poses), np.int64)
    for k, pose in enumerate(poses):
        T = T_cam_tissue @ pose.T_tissue_probe
        rate = model.rate(T[:3, 3], T[:3, 2], sources, elapsed_s=(first + k) * dwell_s)
        out[k] = model.sample(rate, dwell_s, rng)
    return out


def count_guided_revisits(aimed_xy: NDArray[np.float64], counts: NDArray[np.int64],
                          dwell_s: float, background_cps: float | None, n: int,
                          separation_mm: float = 25.0, window_s: float = 0.5
                          ) -> NDArray[np.float64]:
    """Where a surgeon returns after a sweep: the places the probe counted highest.

    A gamma probe's console sounds its count rate; one goes back to where it rose. The rate
    is summed over ``window_s`` (as one hears it); the sweep's frame with the highest rate is
    the first place, then the highest at least ``separation_mm`` from those chosen, as long as
    the rate is twice the background (the background reading, else the sweep's median rate).
    The places are where the probe pointed then; the sources are not consulted.

    Args:
        aimed_xy: (N, 2) the points the probe pointed at, tissue frame, mm.
        counts: (N,) counts of each reading.
        dwell_s: Dwell of a reading, s.
        background_cps: The background reading, cps (None: not taken).
        n: Places at most.
        separation_mm: Least distance between two places, mm.
        window_s: The rate's integration time, s.

    Returns:
        (M, 2) the places, M <= n, hottest first.
    """
    size = max(1, int(round(window_s / dwell_s)))
    rate = ndimage.uniform_filter1d(np.asarray(counts, dtype=np.float64), size,
                                    mode="nearest") / dwell_s
    floor = 2.0 * (background_cps if background_cps is not None else float(np.median(rate)))
    chosen: list[int] = []
    for i in np.argsort(-rate, kind="stable"):
        if len(chosen) == n or rate[i] < floor:
            break
        if all(np.linalg.norm(aimed_xy[i] - aimed_xy[j]) > separation_mm for j in chosen):
            chosen.append(int(i))
    return np.asarray(aimed_xy, dtype=np.float64)[chosen].reshape(-1, 2)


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
