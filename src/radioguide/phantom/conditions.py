"""The marked probe tracked under real imaging conditions: the phantom's degradations (issue 23).

Random working views (probe 20-40 mm over the tissue, tilted up to 40 deg, camera up to 45 deg
off the normal) in three camera-to-tip distance bins, each kept only with enough of the marker
in view (:func:`~radioguide.phantom.scenarios.marker_in_view`), are tracked by a fresh tracker
(the full-frame search that runs after a loss) under each condition: clean, one factor of
:mod:`radioguide.sim.degrade` at a severity, or all factors at once. Under the grasper's jaws
or blood the view is checked again with the features they hide left out: one they leave with
less than two lines of four is tracked (a pose reported there can still be wrong) but not
counted in the detection rate, and is reported as covered. Used by ``radioguide validate
tracking`` and ``bench/tracking_robustness.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypedDict

import numpy as np

from radioguide.marker.design import MarkerDesign
from radioguide.phantom.scenarios import marker_in_view
from radioguide.sim.degrade import SCENE_FACTORS, Degradations, Degrader
from radioguide.sim.motion import PoseRanges, random_poses
from radioguide.sim.render import FramePose, Renderer
from radioguide.sim.scene import Scene
from radioguide.tracking.tracker import ProbeTracker

__all__ = ["BINS_MM", "ConditionResult", "ConditionSummary", "WorkingView", "degradations_for",
           "summarise", "track_conditions", "working_views"]

BINS_MM: tuple[tuple[float, float], ...] = ((50.0, 100.0), (100.0, 150.0), (150.0, 220.0))


@dataclass(frozen=True)
class WorkingView:
    """One kept view: its distance bin, pose and render seed."""

    bin: int
    pose: FramePose
    seed: int


@dataclass(frozen=True)
class ConditionResult:
    """One view tracked under one condition.

    Attributes:
        bin: Distance bin (index into :data:`BINS_MM`).
        detected: Whether a pose was reported.
        tip_mm: Tip error, mm (NaN when not detected).
        axis_deg: Axis error, degrees (NaN when not detected).
        quality: The reported quality (0 when not detected).
        in_view: Whether enough of the marker still shows under the condition (two lines of
            four features, with those under the grasper's jaws or blood not counted). A view
            the condition's occluders leave below that is tracked all the same (a pose it
            reports can still be wrong) but not counted in the detection rate.
    """

    bin: int
    detected: bool
    tip_mm: float
    axis_deg: float
    quality: float
    in_view: bool = True


def working_views(scene: Scene, design: MarkerDesign, per_bin: int, seed: int,
                  draws_per_view: int = 4) -> tuple[list[WorkingView], list[int]]:
    """Random working views with enough of the marker in them, ``per_bin`` in each bin.

    Args:
        scene: The clean scene.
        design: The marker on its probe.
        per_bin: Views wanted per distance bin.
        seed: Seeds the poses (and, by their order, the renders).
        draws_per_view: Poses drawn per view wanted (those without enough marker are left out).

    Returns:
        ``(views, left_out)``: the views, and per bin how many drawn views were left out.
    """
    renderer = Renderer(scene)
    drawn = []
    for b, span in enumerate(BINS_MM):
        rng = np.random.default_rng([seed, b])
        drawn += [(b, p) for p in random_poses(scene, draws_per_view * per_bin, rng,
                                               PoseRanges(camera_distance_mm=span))]
    views: list[WorkingView] = []
    left_out, kept = [0] * len(BINS_MM), [0] * len(BINS_MM)
    for k, (b, pose) in enumerate(drawn):
        if kept[b] == per_bin:
            continue
        if not marker_in_view(design, renderer.render_frame(pose, seed=k), scene.rig.left):
            left_out[b] += 1
            continue
        kept[b] += 1
        views.append(WorkingView(b, pose, k))
    return views, left_out


def degradations_for(name: str, level: str, seed: int) -> Degradations:
    """The degradations of a condition: ``"clean"``, ``"all"`` (every factor) or one factor."""
    if name == "clean":
        return Degradations(seed=seed)
    if name == "all":
        return Degradations.all_at(level, seed=seed)
    return Degradations.only(name, level, seed=seed)


def track_conditions(scene: Scene, design: MarkerDesign, views: list[WorkingView],
                     conditions: list[tuple[str, str]],
                     progress: Callable[[], None] | None = None
                     ) -> dict[tuple[str, str], list[ConditionResult]]:
    """Track every view under every condition with a fresh tracker.

    Args:
        scene: The clean scene the views were drawn in.
        design: The marker.
        views: From :func:`working_views`.
        conditions: ``(name, level)`` pairs: ``("clean", "off")``, ``("all", "moderate")``,
            ``("glare", "mild")``...
        progress: Called once per view and condition.

    Returns:
        Per condition, one result per view, in the views' order.
    """
    # a scene factor's own scene and its renderer, made once (a renderer tiles its texture)
    scenes: dict[tuple[str, str], tuple[Scene, Renderer]] = {}
    renderer = Renderer(scene)
    results: dict[tuple[str, str], list[ConditionResult]] = {c: [] for c in conditions}
    for view in views:
        clean = renderer.render_frame(view.pose, seed=view.seed)
        for name, level in conditions:
            deg = degradations_for(name, level, view.seed)
            where, frame = scene, clean
            if any(getattr(deg, f) > 0 for f in SCENE_FACTORS):
                if (name, level) not in scenes:
                    own = Scene(deg.scene_config(scene.config))
                    scenes[(name, level)] = (own, Renderer(own))
                where, own_renderer = scenes[(name, level)]
                frame = own_renderer.render_frame(view.pose, seed=view.seed)
            image, covered = Degrader(where, deg).apply_covered(frame, "left", view.seed)
            in_view = not covered.any() or marker_in_view(design, frame, where.rig.left,
                                                          hidden=covered)
            res = ProbeTracker(where.rig.left, design, use_optical_flow=False).process(image)
            if res.detected:
                T = res.T_cam_probe
                tip = float(np.linalg.norm(T[:3, 3] - frame.truth.tip_mm))
                cos = float(np.clip(T[:3, 2] @ frame.truth.axis_dir, -1.0, 1.0))
                results[(name, level)].append(ConditionResult(
                    view.bin, True, tip, math.degrees(math.acos(cos)), res.quality, in_view))
            else:
                results[(name, level)].append(ConditionResult(view.bin, False, math.nan,
                                                              math.nan, 0.0, in_view))
            if progress is not None:
                progress()
    return results


class ConditionSummary(TypedDict):
    """One condition's figures (:func:`summarise`); per-bin lists follow :data:`BINS_MM`."""

    rates: list[float]
    detected: list[int]
    views: list[int]
    covered: list[int]
    tip_mm: float
    axis_deg: float
    wrong: int


def summarise(rows: list[ConditionResult], wrong_mm: float = 5.0, wrong_quality: float = 0.5
              ) -> ConditionSummary:
    """A condition's figures: detection rate per bin, tip and axis medians, wrong poses.

    Args:
        rows: One condition's results.
        wrong_mm: A detection further off than this, mm...
        wrong_quality: ...reported with a quality above this is a wrong pose (issue 23: a wrong
            pose is worse than none).

    Returns:
        ``rates`` (per bin, NaN for an empty bin), ``detected`` and ``views`` per bin, over the
        views with enough of the marker in view (:attr:`ConditionResult.in_view`);
        ``covered`` per bin, the views the condition's occluders left with too little;
        ``tip_mm`` and ``axis_deg`` medians over the counted detections (NaN without any);
        ``wrong`` over every detection, counted or not.
    """
    bins = range(len(BINS_MM))
    counted = [r for r in rows if r.in_view]
    views = [sum(1 for r in counted if r.bin == b) for b in bins]
    found = [sum(1 for r in counted if r.bin == b and r.detected) for b in bins]
    det = [r for r in counted if r.detected]
    return {
        "rates": [f / v if v else math.nan for f, v in zip(found, views, strict=True)],
        "detected": found, "views": views,
        "covered": [sum(1 for r in rows if r.bin == b and not r.in_view) for b in bins],
        "tip_mm": float(np.median([r.tip_mm for r in det])) if det else math.nan,
        "axis_deg": float(np.median([r.axis_deg for r in det])) if det else math.nan,
        "wrong": sum(1 for r in rows
                     if r.detected and r.tip_mm > wrong_mm and r.quality > wrong_quality),
    }
