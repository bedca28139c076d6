"""The plain probe's axis in the image under real imaging conditions (issue 23 §2, thesis ch. 7).

Random working views of the plain (Jerry / Coffbee) probe, ``radioguide.sim.random_poses``
(camera 40-220 mm from the tip, probe 20-40 mm over the tissue, held by the grasper), 640 x 512
unless told. The same views under each condition:

- ``clean``: the phantom's render;
- ``border``: the camera moved across its image plane until 60-85 % of the probe's length is
  outside the image: the probe enters from the border, its tip in view;
- each factor of ``radioguide.sim.degrade`` that acts on a plain probe (the strip's factors do
  not), at ``--levels``; ``shadow`` and ``dark_surround`` put dark pixels beside the probe,
  ``instrument`` a second, black instrument behind it;
- ``all``: those factors together at moderate.

Two methods on each view: today's (``axis_points(dark_probe_mask(rgb))``: the dark mask, its
principal axis refined as the bisector of the mask's edges) and the silhouette axis
(``radioguide.sensing.silhouette_axis``: the two straight image edges of the probe, the
cylinder of the probe's known radius that they bound, checked against the probe's length).

Error of a view: the largest distance of the method's axis points (those in the image) from the
true projected axis (a curve under distortion), and the angle between the method's axis and
the true one there. A view counts as right within 3 px and 1 deg (the issue's target: >= 95 %
of views). "wrong, q >= 0.5": the silhouette axis reported off by more than that with a
quality of at least 0.5 (an axis that is wrong is worse than none).

Run: ``.venv-core/bin/python bench/plain_axis.py [--views 40] [--levels moderate]
[--conditions clean,border,shadow]``.
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np

from radioguide.geometry.se3 import apply_transform
from radioguide.phantom.scenarios import probe_from_border, probe_outside_share
from radioguide.sensing.axis import axis_points, dark_probe_mask
from radioguide.sensing.silhouette import silhouette_axis
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, random_poses
from radioguide.sim.degrade import SCENE_FACTORS, SEVERITY, Degradations, Degrader
from radioguide.sim.render import FramePose

# the degradations that act on a plain probe (the others are the printed strip's)
PLAIN_FACTORS = ("instrument", "shadow", "dark_surround", "haze", "defocus", "motion_blur",
                 "exposure", "colour_cast", "noise", "compression", "distortion")


def _true_curve(T_cam_probe: np.ndarray, camera, length_mm: float) -> np.ndarray:  # noqa: ANN001
    """The projected axis, extended well past both ends, densely sampled (pixels)."""
    z = np.linspace(-4.0 * length_mm, 3.0 * length_mm, 3000)
    pts = apply_transform(T_cam_probe, np.column_stack([np.zeros_like(z), np.zeros_like(z), z]))
    pts = pts[pts[:, 2] > 1.0]
    return cv2.projectPoints(pts, np.zeros(3), np.zeros(3), camera.K,
                             camera.dist)[0].reshape(-1, 2)


def _errors(points: np.ndarray, curve: np.ndarray, width: int, height: int
            ) -> tuple[float, float]:
    """(largest distance in px, angle in deg) of axis points from the true curve."""
    if not np.all(np.isfinite(points)):
        return math.nan, math.nan
    inside = (points[:, 0] >= 0) & (points[:, 0] < width) & (points[:, 1] >= 0) \
        & (points[:, 1] < height)
    if inside.sum() < 2:
        return math.nan, math.nan
    p = points[inside]
    d = np.linalg.norm(p[:, None, :] - curve[None, :, :], axis=2)
    nearest = d.argmin(axis=1)
    ours = p[-1] - p[0]
    theirs = curve[nearest[-1]] - curve[nearest[0]]
    if np.linalg.norm(theirs) < 1e-9 or np.linalg.norm(ours) < 1e-9:
        return float(d.min(axis=1).max()), math.nan
    cos = abs(float(ours @ theirs)) / (np.linalg.norm(ours) * np.linalg.norm(theirs))
    return float(d.min(axis=1).max()), math.degrees(math.acos(min(1.0, cos)))


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--views", type=int, default=40)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=512)
    parser.add_argument("--levels", default="moderate")
    parser.add_argument("--conditions", default=",".join(("clean", "border", *PLAIN_FACTORS,
                                                          "all")))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    base = SceneConfig(seed=2, probe_variant="plain",
                       laparoscope=LaparoscopeConfig(width=args.width, height=args.height))
    scene = Scene(base)
    poses = random_poses(scene, args.views, np.random.default_rng(args.seed))
    rng = np.random.default_rng([args.seed, 1])
    border: list[FramePose] = []
    renderer = Renderer(scene)
    while len(border) < args.views:
        moved = probe_from_border(scene, random_poses(scene, 1, rng)[0], rng)
        if moved is not None and 0.6 <= probe_outside_share(scene, moved) <= 0.85:
            border.append(moved)
    conditions: list[tuple[str, Degradations, list[FramePose]]] = []
    for name in args.conditions.split(","):
        if name == "clean":
            conditions.append((name, Degradations(seed=args.seed), poses))
        elif name == "border":
            conditions.append((name, Degradations(seed=args.seed), border))
        elif name == "all":
            values = dict.fromkeys(PLAIN_FACTORS, SEVERITY["moderate"])
            conditions.append(("all at moderate", Degradations(seed=args.seed, **values),
                               poses))
        else:
            for level in args.levels.split(","):
                conditions.append((f"{name} {level}",
                                   Degradations.only(name, level, seed=args.seed), poses))
    print(f"plain probe, {args.width} x {args.height}, {args.views} views a condition, "
          f"seed {args.seed}; border views: 60-85 % of the probe outside the image")
    print("| condition | method | within 3 px and 1 deg | not found | median px / deg "
          "(found) | wrong, q >= 0.5 | ms a view |")
    print("|---|---|---|---|---|---|---|")
    for name, deg, views in conditions:
        scene_c = Scene(deg.scene_config(base)) if any(getattr(deg, f) > 0
                                                       for f in SCENE_FACTORS) else scene
        render_c = renderer if scene_c is scene else Renderer(scene_c)
        degrader = Degrader(scene_c, deg)
        cam = scene_c.rig.left
        rows: dict[str, list[tuple[float, float, float, float]]] = {"today": [], "silhouette": []}
        for i, pose in enumerate(views):
            frame = render_c.render_frame(pose, seed=i)
            rgb = degrader.apply(frame, "left", i)
            curve = _true_curve(frame.truth.T_cam_probe, cam, scene_c.probe.length_mm)
            t0 = time.perf_counter()
            pts = axis_points(dark_probe_mask(rgb))
            t1 = time.perf_counter()
            found = silhouette_axis(rgb, cam)
            t2 = time.perf_counter()
            rows["today"].append((*_errors(pts, curve, cam.width, cam.height), 1.0, t1 - t0))
            rows["silhouette"].append((*_errors(found.points_px, curve, cam.width, cam.height),
                                       found.quality, t2 - t1))
        for method, r in rows.items():
            a = np.array(r)
            px, deg_err, quality = a[:, 0], a[:, 1], a[:, 2]
            seen = np.isfinite(px)
            right = seen & (px <= 3.0) & (deg_err <= 1.0)
            wrong = seen & ~right & (quality >= 0.5)
            med = f"{np.median(px[seen]):.2f} / {np.nanmedian(deg_err[seen]):.2f}" if seen.any() \
                else "-"
            print(f"| {name} | {method} | {100 * right.mean():.0f} % | "
                  f"{100 * (~seen).mean():.0f} % | {med} | "
                  f"{int(wrong.sum()) if method == 'silhouette' else '-'} | "
                  f"{1000 * np.median(a[:, 3]):.0f} |")


if __name__ == "__main__":
    main()
