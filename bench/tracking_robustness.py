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
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from radioguide.marker import MarkerDesign, write_marker
from radioguide.phantom.conditions import (
    BINS_MM,
    ConditionResult,
    summarise,
    track_conditions,
    working_views,
)
from radioguide.sim import LaparoscopeConfig, Scene, SceneConfig
from radioguide.sim.degrade import FACTORS, SCENE_FACTORS, SEVERITY


def run_design(design: MarkerDesign, base: SceneConfig, conditions: list[tuple[str, str]],
               poses_per_bin: int, seed: int
               ) -> tuple[dict[tuple[str, str], list[ConditionResult]], list[int]]:
    """Per condition, the result of every view kept, and per bin the views left out (too
    little of the marker in view)."""
    with tempfile.TemporaryDirectory() as tmp:
        write_marker(design, Path(tmp) / "marker")
        scene = Scene(replace(base, marker_path=str(Path(tmp) / "marker" / "marker.json")))
        views, left_out = working_views(scene, design, poses_per_bin, seed)
        return track_conditions(scene, design, views, conditions), left_out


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
    kept = " / ".join(str(n) for n in summarise(ours[conditions[0]])["views"])
    print(f"{args.width} x {args.height}, {kept} views per bin with enough of the marker "
          f"in view ({skipped} drawn views left out), seed {args.seed}, "
          f"{time.perf_counter() - t0:.0f} s; detection "
          f"per bin ({bins} mm), tip / axis median, wrong poses (> 5 mm at quality > 0.5); "
          "thesis design (no face code) beside")
    print("covered: views the grasper's jaws or blood leave with less than two lines of four "
          "features showing, per bin (tracked, their poses among the wrong ones, not counted "
          "in the rate)")
    print(f"{'condition':<22} {'severity':>16} | {'detected, ours':>16} {'covered':>9} "
          f"{'tip mm':>7} {'axis deg':>8} {'wrong':>5} | {'thesis design':>16} {'tip mm':>7} "
          f"{'wrong':>5}")
    for cond in conditions:
        a, b = summarise(ours[cond]), summarise(thesis[cond])
        rate = " ".join(f"{100 * r:3.0f}" for r in a["rates"])
        rate_b = " ".join(f"{100 * r:3.0f}" for r in b["rates"])
        covered = "/".join(str(n) for n in a["covered"])
        level = cond[1] if cond[0] != "clean" else ""
        sev = f"{level} ({SEVERITY[level]:.2f})" if level else ""
        print(f"{cond[0]:<22} {sev:>16} | {rate:>16} {covered:>9} {a['tip_mm']:>7.2f} "
              f"{a['axis_deg']:>8.2f} {a['wrong']:>5} | {rate_b:>16} {b['tip_mm']:>7.2f} "
              f"{b['wrong']:>5}")


if __name__ == "__main__":
    main()
