"""Calibration on the phantom: cameras from board views, the probe from a pivot recording.

Cameras: ``sim board-views`` recordings (a 9x6 chessboard, 5 mm squares, the 1280 x 720
laparoscope with k1 = -0.3 and 0.5 degrees of toe-in; 20 sharp views, 2 blurred, 1 repeat) per
seed, calibrated as ``radioguide calibrate camera`` does. Errors against the rendering truth;
the baseline is the same calibration without the screening (every detected view used, the
blurred and repeated ones included).

Probe: a strip wrapped off (1.5 mm further from the tip, turned 5 degrees, tilted 1 degree),
a 40-frame pivot recording and a 30-frame working session (``random_poses``) at 1280 x 720.
The tip and axis found are compared with those in the frame the tracker reports on the working
session (median over its frames); the baseline is the uncalibrated marker (tip at the origin,
axis +z). Then the working session's tip error in the camera frame, per frame, with and
without the correction.
Run: ``.venv-core/bin/python bench/calibration.py [--seeds N]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from radioguide.calibration import CalibrationBoard, calibrate_stereo, screen_views
from radioguide.calibration.probe import calibrate_probe
from radioguide.geometry import invert_transform, load_stereo_calibration
from radioguide.marker import MarkerDesign, write_marker
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, random_poses
from radioguide.sim.board import write_board_views
from radioguide.sim.motion import pivot_poses
from radioguide.tracking import ProbeTracker

WRAP = (1.5, 5.0, 1.0)


def _views(folder: Path):
    return [(p.stem, cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)) for p in sorted(folder.iterdir())]


def _camera_row(seed: int, tmp: Path) -> dict[str, float]:
    board = CalibrationBoard("chessboard", (9, 6), 5.0)
    lap = LaparoscopeConfig(width=1280, height=720, toe_in_deg=0.5, distortion=(-0.3, 0.036, 0, 0,
                                                                               0))
    folder = write_board_views(tmp / f"bv{seed}", board, lap.rig(), 20, seed=seed)
    truth = load_stereo_calibration(folder / "truth.yaml")
    out = {}
    for label, screened in (("screened", True), ("all views", False)):
        t0 = time.perf_counter()
        left, right = (screen_views(board, _views(folder / side)) for side in ("left", "right"))
        if not screened:
            for v in left + right:
                if v.detection is not None:
                    v.rejected = ""
        cal = calibrate_stereo(board, left, right, truth.left.size)
        seconds = time.perf_counter() - t0
        f_err = max(abs(cal.rig.left.K[0, 0] / truth.left.K[0, 0] - 1),
                    abs(cal.rig.right.K[0, 0] / truth.right.K[0, 0] - 1)) * 100
        c_err = max(np.abs(cal.rig.left.K[:2, 2] - truth.left.K[:2, 2]).max(),
                    np.abs(cal.rig.right.K[:2, 2] - truth.right.K[:2, 2]).max())
        b_err = abs(cal.rig.baseline_mm / truth.baseline_mm - 1) * 100
        out[label] = (f_err, c_err, b_err, cal.rms_px, len(cal.pairs), seconds)
    return out


def _probe_rows(tmp: Path) -> list[tuple[str, str, str]]:
    design = MarkerDesign.for_working_range(face_code=False)
    marker = write_marker(design, tmp / "marker")
    scene = Scene(SceneConfig(seed=3, probe_variant="marker", marker_path=str(marker),
                              laparoscope=LaparoscopeConfig(width=1280, height=720),
                              marker_wrap=WRAP))
    renderer = Renderer(scene)
    cam = scene.rig.left
    poses, images = [], []
    tracker = ProbeTracker(cam, design)
    for i, pose in enumerate(pivot_poses(scene, 40, np.random.default_rng(0))):
        rgb = renderer.render_frame(pose, seed=i).left.rgb
        res = tracker.process(rgb)
        poses.append(res.T_cam_probe if res.tracked_by == "detection" else np.full((4, 4), np.nan))
        images.append(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    t0 = time.perf_counter()
    cal = calibrate_probe(poses, images, cam, design.radius_mm, design.body_length_mm)
    seconds = time.perf_counter() - t0
    tips, axes, err_raw, err_cal = [], [], [], []
    for i, pose in enumerate(random_poses(scene, 30, np.random.default_rng(5))):
        rgb = renderer.render_frame(pose, seed=100 + i).left.rgb
        res = ProbeTracker(cam, design).process(rgb)
        if not res.detected:
            continue
        T_true = invert_transform(pose.T_tissue_cam) @ pose.T_tissue_probe
        T_marker_cam = invert_transform(res.T_cam_probe)
        tips.append(T_marker_cam[:3, :3] @ T_true[:3, 3] + T_marker_cam[:3, 3])
        axes.append(T_marker_cam[:3, :3] @ T_true[:3, 2])
        err_raw.append(np.linalg.norm(res.tip_mm - T_true[:3, 3]))
        err_cal.append(np.linalg.norm(res.in_probe_frame(cal.T_marker_probe).tip_mm
                                      - T_true[:3, 3]))
    tip_ref = np.median(tips, axis=0)
    axis_ref = np.mean(axes, axis=0) / np.linalg.norm(np.mean(axes, axis=0))

    def angle(a: np.ndarray) -> float:
        return float(np.rad2deg(np.arccos(np.clip(a @ axis_ref, -1, 1))))

    return [
        ("tip in the marker's frame, error (mm)",
         f"{np.linalg.norm(cal.T_marker_probe[:3, 3] - tip_ref):.3f}",
         f"{np.linalg.norm(tip_ref):.3f}"),
        ("axis in the marker's frame, error (deg)", f"{angle(cal.T_marker_probe[:3, 2]):.3f}",
         f"{angle(np.array([0.0, 0.0, 1.0])):.3f}"),
        ("working session: tip error median / p90 (mm)",
         f"{np.median(err_cal):.2f} / {np.percentile(err_cal, 90):.2f}",
         f"{np.median(err_raw):.2f} / {np.percentile(err_raw, 90):.2f}"),
        ("pivot RMS (mm), poses used, rocking (deg)",
         f"{cal.pivot.rms_mm:.2f}, {int(cal.pivot.inliers.sum())}/40, "
         f"{cal.pivot.spread_deg:.0f}", "-"),
        ("outline planes, axis misfit (deg), time (s)",
         f"{cal.axis_planes}, {cal.axis_misfit_deg:.2f}, {seconds:.1f}", "-"),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        print("Cameras (stereo, 1280x720): screened views | all detected views (baseline)")
        print("| seed | focal err % | principal pt err px | baseline err % | RMS px | pairs "
              "| s |")
        print("|---|---|---|---|---|---|---|")
        for seed in range(args.seeds):
            row = _camera_row(seed, tmp)
            cells = [" / ".join(fmt.format(row[k][j]) for k in ("screened", "all views"))
                     for j, fmt in enumerate(("{:.3f}", "{:.2f}", "{:.3f}", "{:.3f}", "{}",
                                              "{:.1f}"))]
            print(f"| {seed} | " + " | ".join(cells) + " |")
        print()
        print(f"Probe (strip wrapped off by {WRAP[0]} mm, {WRAP[1]} deg, {WRAP[2]} deg tilt)")
        print("| figure | calibrated | uncalibrated (baseline) |")
        print("|---|---|---|")
        for name, a, b in _probe_rows(tmp):
            print(f"| {name} | {a} | {b} |")


if __name__ == "__main__":
    main()
