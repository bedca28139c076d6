"""Tracking under real imaging conditions: detection, tip and axis error per degradation (issue 23).

Random working views of the marked probe (``radioguide.sim.random_poses``: probe 20-40 mm over
the tissue, tilted up to 40 deg, camera up to 45 deg off the normal) in three camera-to-tip
distance bins, 50-100, 100-150 and 150-220 mm. Each view is tracked by a fresh tracker (a
full-frame search, as after a loss) on the left image: clean, under each factor of
``radioguide.sim.degrade`` at each severity, and under all of them at moderate. The same views
are tracked with the thesis design (no face code) in the same run, as the baseline.

A view counts only when enough of the marker is in it: the issue asks for views down to two
lines of four features in view, and a random pose often leaves the probe mostly outside the
image, or turned so that its lines face away. A line feature is in view when it projects
inside the image (3 px from its edge), faces the camera (within 70 deg) and is what the clean
render shows at its pixel (the probe's body at its depth: not hidden by the grasper or the
probe itself); a view is kept with two lines of at least four. Views are drawn until each
bin has ``--poses`` of them; those left out are counted and not tracked.

Figures per condition: detection rate per bin, tip and axis error medians over the
detections, and wrong poses: detections more than 5 mm off reported with quality above 0.5 (a
wrong pose is worse than none). Targets (issue 23): >= 99 % at each single factor at moderate,
>= 97 % with all combined at moderate in 50-160 mm, tip median <= 0.5 mm, axis <= 0.5 deg, no
wrong pose.

Run: ``.venv-core/bin/python bench/tracking_robustness.py [--poses 20] [--width 1280
--height 720] [--levels mild,moderate,severe] [--factors glare,haze]``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from radioguide.marker import MarkerDesign, write_marker
from radioguide.sim import LaparoscopeConfig, PoseRanges, Renderer, Scene, SceneConfig, kernels
from radioguide.sim.degrade import FACTORS, SCENE_FACTORS, SEVERITY, Degradations, Degrader
from radioguide.tracking import ProbeTracker

BINS_MM = ((50.0, 100.0), (100.0, 150.0), (150.0, 220.0))


def _views(config: SceneConfig, poses_per_bin: int, seed: int) -> list[tuple[int, object]]:
    """``(bin, pose)`` of the random working views."""
    from radioguide.sim import random_poses

    scene = Scene(config)
    out = []
    for b, rng_mm in enumerate(BINS_MM):
        rng = np.random.default_rng([seed, b])
        out += [(b, p) for p in random_poses(scene, poses_per_bin, rng,
                                             PoseRanges(camera_distance_mm=rng_mm))]
    return out


def _enough_in_view(design: MarkerDesign, frame, camera) -> bool:  # noqa: ANN001 - bench helper
    """Whether two lines of the marker show at least four features each (module docstring)."""
    T = frame.truth.T_cam_probe
    feats = [f for f in design.features() if f.line >= 0]
    xyz = np.array([f.xyz for f in feats]) @ T[:3, :3].T + T[:3, 3]
    normal = np.array([[math.cos(design.line_angle(f.line)), math.sin(design.line_angle(f.line)),
                        0.0] for f in feats]) @ T[:3, :3].T
    facing = np.einsum("nk,nk->n", normal, -xyz / np.linalg.norm(xyz, axis=1, keepdims=True))
    px = camera.project(xyz)
    h, w = frame.left.depth.shape
    inside = (np.all(np.isfinite(px), axis=1) & (px[:, 0] >= 3) & (px[:, 0] < w - 3)
              & (px[:, 1] >= 3) & (px[:, 1] < h - 3))
    seen = np.zeros(len(feats), bool)
    iu = np.round(np.nan_to_num(px)).astype(int)
    for i in np.nonzero(inside & (facing > math.cos(math.radians(70.0))))[0]:
        u, v = iu[i]
        seen[i] = (frame.left.part[v, u] == kernels.PART_PROBE_BODY
                   and abs(float(frame.left.depth[v, u]) - xyz[i, 2]) < 1.0)
    per_line = np.bincount([f.line for f, s in zip(feats, seen, strict=True) if s],
                           minlength=design.n_lines)
    return int(np.sum(per_line >= 4)) >= 2


def _errors(res, truth) -> tuple[float, float]:  # noqa: ANN001 - bench helper
    T = res.T_cam_probe
    tip = float(np.linalg.norm(T[:3, 3] - truth.tip_mm))
    cos = float(np.clip(T[:3, 2] @ truth.axis_dir, -1.0, 1.0))
    return tip, math.degrees(math.acos(cos))


def run_design(design: MarkerDesign, base: SceneConfig, conditions: list[tuple[str, str]],
               poses_per_bin: int, seed: int
               ) -> tuple[dict[tuple[str, str], list[tuple]], list[int]]:
    """Per condition, ``(bin, detected, tip_mm, axis_deg, quality)`` of every view kept, and
    per bin the views left out (too little of the marker in view)."""
    with tempfile.TemporaryDirectory() as tmp:
        write_marker(design, Path(tmp) / "marker")
        config = replace(base, marker_path=str(Path(tmp) / "marker" / "marker.json"))
        # drawn until each bin has its views with enough of the marker in them
        views = _views(config, 4 * poses_per_bin, seed)
        scenes: dict[tuple[str, str], Scene] = {}
        results: dict[tuple[str, str], list[tuple]] = {c: [] for c in conditions}
        left_out, kept = [0] * len(BINS_MM), [0] * len(BINS_MM)
        clean_scene = Scene(config)
        renderer = Renderer(clean_scene)
        for k, (b, pose) in enumerate(views):
            if kept[b] == poses_per_bin:
                continue
            clean = renderer.render_frame(pose, seed=k)
            if not _enough_in_view(design, clean, clean_scene.rig.left):
                left_out[b] += 1
                continue
            kept[b] += 1
            for name, level in conditions:
                deg = (Degradations(seed=k) if name == "clean" else
                       Degradations.all_at(level, seed=k) if name == "all" else
                       Degradations.only(name, level, seed=k))
                scene, frame = clean_scene, clean
                if any(getattr(deg, f) > 0 for f in SCENE_FACTORS):
                    if (name, level) not in scenes:
                        scenes[(name, level)] = Scene(deg.scene_config(config))
                    scene = scenes[(name, level)]
                    frame = Renderer(scene).render_frame(pose, seed=k)
                image = Degrader(scene, deg).apply(frame, "left", k)
                res = ProbeTracker(scene.rig.left, design).process(image)
                if res.detected:
                    tip, axis = _errors(res, frame.truth)
                    results[(name, level)].append((b, True, tip, axis, res.quality))
                else:
                    results[(name, level)].append((b, False, math.nan, math.nan, 0.0))
    return results, left_out


def _summary(rows: list[tuple]) -> dict[str, object]:
    arr = np.array([(b, d, t, a, q) for b, d, t, a, q in rows], dtype=float)
    rates = [float(arr[arr[:, 0] == b, 1].mean()) if (arr[:, 0] == b).any() else math.nan
             for b in range(len(BINS_MM))]
    det = arr[arr[:, 1] > 0]
    wrong = int(np.sum((det[:, 2] > 5.0) & (det[:, 4] > 0.5))) if len(det) else 0
    return {"rates": rates,
            "tip": float(np.median(det[:, 2])) if len(det) else math.nan,
            "axis": float(np.median(det[:, 3])) if len(det) else math.nan, "wrong": wrong}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=20, help="views per distance bin")
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--levels", default="mild,moderate,severe")
    parser.add_argument("--factors", default=",".join((*FACTORS, *SCENE_FACTORS)))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    levels = args.levels.split(",")
    conditions = [("clean", "off")] + [(f, lv) for f in args.factors.split(",")
                                       for lv in levels] + [("all", "moderate")]
    base = SceneConfig(seed=args.seed, probe_variant="marker",
                       laparoscope=LaparoscopeConfig(width=args.width, height=args.height))
    t0 = time.perf_counter()
    ours, left_out = run_design(MarkerDesign.for_working_range(), base, conditions, args.poses,
                                args.seed)
    thesis, _ = run_design(MarkerDesign.for_working_range(face_code=False), base, conditions,
                           args.poses, args.seed)
    bins = " / ".join(f"{int(lo)}-{int(hi)}" for lo, hi in BINS_MM)
    skipped = " / ".join(f"{n}" for n in left_out)
    # fewer than --poses in a bin when its drawn views ran out
    kept = " / ".join(str(sum(1 for row in ours[conditions[0]] if row[0] == b))
                      for b in range(len(BINS_MM)))
    print(f"{args.width} x {args.height}, {kept} views per bin with enough of the marker "
          f"in view ({skipped} drawn views left out), seed {args.seed}, "
          f"{time.perf_counter() - t0:.0f} s; detection "
          f"per bin ({bins} mm), tip / axis median, wrong poses (> 5 mm at quality > 0.5); "
          "thesis design (no face code) beside")
    print(f"{'condition':<22} {'severity':>16} | {'detected, ours':>16} {'tip mm':>7} "
          f"{'axis deg':>8} {'wrong':>5} | {'thesis design':>16} {'tip mm':>7} {'wrong':>5}")
    for cond in conditions:
        a, b = _summary(ours[cond]), _summary(thesis[cond])
        rate = " ".join(f"{100 * r:3.0f}" for r in a["rates"])  # type: ignore[union-attr]
        rate_b = " ".join(f"{100 * r:3.0f}" for r in b["rates"])  # type: ignore[union-attr]
        level = cond[1] if cond[0] != "clean" else ""
        sev = f"{level} ({SEVERITY[level]:.2f})" if level else ""
        print(f"{cond[0]:<22} {sev:>16} | {rate:>16} {a['tip']:>7.2f} {a['axis']:>8.2f} "
              f"{a['wrong']:>5} | {rate_b:>16} {b['tip']:>7.2f} {b['wrong']:>5}")


if __name__ == "__main__":
    main()
