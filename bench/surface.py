"""Surface and sensing-area benchmark on the phantom (issue targets; thesis ch. 3, 5, 7).

Part 1, depth: each surface method's median / 90th-percentile absolute depth error on the
tissue, its coverage and its frames/s, beside plain SGBM (no WLS filter) as the baseline
measured on the same frames: stereo SGBM + WLS, structured light camera-projector and
camera-camera, and SfM over a short sweep.

Part 2, sensing point: the axis-surface intersection against the phantom's exact point at
50-150 mm working distance, 3D (mm) and left-image (px) error, with the true probe pose (the
surface's share of the error) and with the marker tracker's pose (end to end).

Run: ``.venv/bin/python bench/surface.py [--quick]`` (quick: 640 x 512 and fewer frames).
"""

from __future__ import annotations

import sys
import time

import cv2
import numpy as np

from radioguide.marker import MarkerDesign
from radioguide.sensing import intersect_point_cloud, intersect_surface
from radioguide.sim import (
    LaparoscopeConfig,
    PoseRanges,
    Renderer,
    Scene,
    SceneConfig,
    random_poses,
    sweep_trajectory,
)
from radioguide.sim.structured_light import projector_model, render_structured_light
from radioguide.surface import StereoConfig, StereoDepth, depth_accuracy
from radioguide.surface.sfm import SfmConfig, reconstruct_sweep
from radioguide.surface.structured_light import (
    decode_projector,
    depth_from_projector,
    depth_from_stereo_codes,
)
from radioguide.tracking import ProbeTracker


def _row(name: str, accs: list, seconds: list[float]) -> None:
    med = np.median([a.median_mm for a in accs])
    p90 = np.median([a.p90_mm for a in accs])
    cov = np.mean([a.coverage for a in accs])
    bias = np.median([a.bias_mm for a in accs])
    fps = len(seconds) / sum(seconds)
    print(f"{name:<34} | {med:>9.2f} | {p90:>9.2f} | {bias:>+9.2f} | {cov:>8.0%} | "
          f"{fps:>9.2f}")


def depth_part(scene: Scene, renderer: Renderer, n: int, n_sl: int) -> None:
    poses = random_poses(scene, n, np.random.default_rng(7),
                         PoseRanges(camera_distance_mm=(50.0, 150.0)))
    frames = [renderer.render_frame(p, seed=i) for i, p in enumerate(poses)]
    print(f"{'depth method':<34} | {'median mm':>9} | {'p90 mm':>9} | {'bias mm':>9} | "
          f"{'coverage':>8} | {'frames/s':>9}")
    print("-" * 94)
    for name, cfg in (("SGBM (baseline)", StereoConfig(wls=False, symmetric=False)),
                      ("SGBM + WLS, matched one way", StereoConfig(symmetric=False)),
                      ("SGBM + WLS", StereoConfig()),
                      ("SGBM + WLS, half resolution", StereoConfig(downscale=2))):
        sd = StereoDepth(scene.rig, cfg)
        accs, secs = [], []
        for f in frames:
            t0 = time.perf_counter()
            s = sd.compute(f.left.rgb, f.right.rgb)
            secs.append(time.perf_counter() - t0)
            accs.append(depth_accuracy(s, f.left.depth, f.left.part == 1))
        _row(name, accs, secs)
    proj_cam, T_cam_proj = projector_model(renderer)
    acc_cp, acc_cc, sec_cp, sec_cc = [], [], [], []
    for i, (p, f) in enumerate(zip(poses[:n_sl], frames[:n_sl], strict=True)):
        sl = render_structured_light(renderer, p, seed=100 + i)
        t0 = time.perf_counter()
        left = decode_projector(sl["left"].images)
        s = depth_from_projector(left, scene.rig.left, proj_cam, T_cam_proj)
        sec_cp.append(time.perf_counter() - t0)
        acc_cp.append(depth_accuracy(s, f.left.depth, f.left.part == 1))
        t0 = time.perf_counter()
        left = decode_projector(sl["left"].images)
        right = decode_projector(sl["right"].images)
        s = depth_from_stereo_codes(left, right, scene.rig)
        sec_cc.append(time.perf_counter() - t0)
        acc_cc.append(depth_accuracy(s, f.left.depth, f.left.part == 1))
    _row("structured light, camera-projector", acc_cp, sec_cp)
    _row("structured light, camera-camera", acc_cc, sec_cc)
    sweep = sweep_trajectory(scene, 8, np.random.default_rng(2), camera_motion_mm=15.0)
    sf = [renderer.render_frame(p, seed=i) for i, p in enumerate(sweep)]
    t0 = time.perf_counter()
    res = reconstruct_sweep([f.left.rgb for f in sf], scene.rig, [f.right.rgb for f in sf],
                            SfmConfig(threads=2))
    dt = time.perf_counter() - t0
    acc = depth_accuracy(res.surface, sf[0].left.depth, sf[0].left.part == 1)
    _row(f"SfM, 8 stereo frames ({res.n_registered}/{res.n_images} reg.)", [acc], [dt])
    print("(SfM coverage: sparse points splatted in the first view; its frames/s is per sweep)")


def sensing_part(width: int, height: int, n: int) -> None:
    scene = Scene(SceneConfig(seed=4, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=width, height=height)))
    renderer = Renderer(scene)
    design = MarkerDesign.for_working_range()
    poses = random_poses(scene, n, np.random.default_rng(9),
                         PoseRanges(camera_distance_mm=(50.0, 150.0)))
    sd = StereoDepth(scene.rig)
    rows: dict[str, list[tuple[float, float]]] = {k: [] for k in (
        "true pose, exact depth (sanity)", "true pose, stereo WLS, ray march",
        "true pose, stereo WLS, point cloud", "tracked pose, stereo WLS, ray march")}
    missed = 0
    for i, p in enumerate(poses):
        f = renderer.render_frame(p, seed=i)
        t = f.truth
        if not t.intersection_visible["left"]:
            continue
        surf = sd.compute(f.left.rgb, f.right.rgb)
        exact = surf.__class__(f.left.depth, scene.rig.left, "truth")
        track = ProbeTracker(scene.rig.left, design, use_optical_flow=False).process(f.left.rgb)
        cases = {
            "true pose, exact depth (sanity)": intersect_surface(exact, t.tip_mm, t.axis_dir),
            "true pose, stereo WLS, ray march": intersect_surface(surf, t.tip_mm, t.axis_dir),
            "true pose, stereo WLS, point cloud": intersect_point_cloud(
                surf.points(), t.tip_mm, t.axis_dir, surface=surf),
        }
        if track.detected:
            cases["tracked pose, stereo WLS, ray march"] = intersect_surface(
                surf, track.tip_mm, track.axis_dir)
        else:
            missed += 1
        for name, res in cases.items():
            if res.found:
                rows[name].append((float(np.linalg.norm(res.point_mm - t.intersection_mm)),
                                   float(np.linalg.norm(res.pixel_left
                                                        - t.intersection_px["left"]))))
    print(f"\nsensing point at {width} x {height}, 50-150 mm "
          f"(targets: median <= 1 mm and <= 5 px; thesis ch. 7 learned: 7.4 mm, 70.5 px)")
    print(f"{'case':<38} | {'found':>7} | {'median mm':>9} | {'p90 mm':>7} | {'median px':>9}")
    print("-" * 82)
    for name, vals in rows.items():
        if not vals:
            print(f"{name:<38} | {0:>7} |")
            continue
        e = np.array(vals)
        print(f"{name:<38} | {len(e):>7} | {np.median(e[:, 0]):>9.2f} | "
              f"{np.percentile(e[:, 0], 90):>7.2f} | {np.median(e[:, 1]):>9.2f}")
    print(f"(tracker lost the probe in {missed} frames)")


def main() -> None:
    cv2.setNumThreads(2)
    quick = "--quick" in sys.argv
    w, h = (640, 512) if quick else (1280, 1024)
    scene = Scene(SceneConfig(seed=3, laparoscope=LaparoscopeConfig(width=w, height=h)))
    print(f"depth at {w} x {h} on {2} cores, tissue pixels only, 50-150 mm")
    depth_part(scene, Renderer(scene), 4 if quick else 10, 1 if quick else 3)
    sensing_part(w, h, 10 if quick else 30)


if __name__ == "__main__":
    main()
