"""Hot-spot localisation on the phantom, by scan protocol, beside the map's peak as a baseline.

For each seed the phantom's tissue is seen by the left camera (its true depth map, the probe
out of view, is the surface); two 99mTc sources (2 MBq, 5 and 10 mm deep) lie under the sweep
where it passes most often, as in ``radioguide demo``. The probe follows ``sweep_trajectory``;
each frame gives one reading simulated from the true pose with the count model (Poisson), while
the map receives the pose with tracking noise (tip 0.3 mm, axis 0.5 degrees per axis, normal)
and the sensing distance marched on the surface. No images are rendered, so the protocols can
be long and many.

Protocols: ``demo`` is the demo's sweep (8 s, the axis leaning about 60 degrees from the
normal, nearly one direction); ``demo+fulcrum`` the same about a trocar 150 mm back;
``40deg 30s`` a 30 s scan leaning 40 degrees (the working range's limit) about the fulcrum;
``20deg 30s`` likewise at 20 degrees. The error is the distance from the surface point above a
source to the nearest hot spot (a miss counts as no hot spot); false spots are hot spots more
than 15 mm from every source. The baseline is the peak of the map (the highest smoothed cell)
within 25 mm of the source: what the colour map alone shows. Run:
``.venv/bin/python bench/hot_spots.py [--seeds N]``.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np

from radioguide.gamma import CountModel, GammaMap
from radioguide.gamma.gamma_map import _smoothed as smoothed
from radioguide.geometry.se3 import invert_transform
from radioguide.pipeline.demo import place_sources, sources_in_camera
from radioguide.sensing.intersect import march_ray
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory
from radioguide.sim.kernels import PART_TISSUE
from radioguide.sim.render import FramePose
from radioguide.surface import SurfaceEstimate

TIP_NOISE_MM = 0.3
AXIS_NOISE_RAD = math.radians(0.5)
FALSE_SPOT_MM = 15.0
BASELINE_RADIUS_MM = 25.0


@dataclass(frozen=True)
class Protocol:
    """A scan: frames at 25 frames/s, the fulcrum distance and the lean (None: the demo's)."""

    name: str
    frames: int
    fulcrum_mm: float | None
    tilt_deg: float | None


PROTOCOLS = (
    Protocol("demo", 200, None, None),
    Protocol("demo+fulcrum", 200, 150.0, None),
    Protocol("40deg 30s", 750, 150.0, 40.0),
    Protocol("20deg 30s", 750, 150.0, 20.0),
)


def _map_peak_near(gm: GammaMap, point: np.ndarray) -> float:
    """Distance from ``point`` to the highest smoothed map cell within the baseline radius."""
    v = gm.values()
    known = np.isfinite(v)
    smooth = smoothed(v, 2.0)
    d = np.linalg.norm(np.nan_to_num(gm.points - point, nan=1e9), axis=2)
    smooth[~known | (d > BASELINE_RADIUS_MM)] = -np.inf
    if not np.isfinite(smooth.max()):
        return math.nan
    return float(d.ravel()[int(np.argmax(smooth))])


def run_protocol(protocol: Protocol, seed: int) -> tuple[list[float], list[float], int]:
    """Hot-spot and baseline errors (per source) and the false spots of one seeded scan."""
    scene = Scene(SceneConfig(seed=seed, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    rng = np.random.default_rng([seed, 5])
    poses = sweep_trajectory(scene, protocol.frames, rng, camera_distance_mm=100.0,
                             fulcrum_mm=protocol.fulcrum_mm, probe_tilt_deg=protocol.tilt_deg)
    hits = np.array([p.T_tissue_probe[:3, 3] + 25.0 * p.T_tissue_probe[:3, 2] for p in poses])
    depths = (5.0, 10.0)
    scene.sources = place_sources(scene, hits, depths, 2.0)
    # the tissue alone (the probe lifted out of view): the surface the pipeline would build
    # up over the session, with no hole where the probe hid it in the first frame
    away = poses[0].T_tissue_probe.copy()
    away[2, 3] += 2000.0
    view = Renderer(scene).render_frame(FramePose(poses[0].T_tissue_cam, away, 0.0), seed=0).left
    depth = np.where(view.part == PART_TISSUE, view.depth, 0.0).astype(np.float32)
    surface = SurfaceEstimate(depth, scene.rig.left, "truth")
    T_cam_tissue = invert_transform(poses[0].T_tissue_cam)
    sources, above = sources_in_camera(scene, T_cam_tissue)
    model = CountModel()
    gm = GammaMap(surface, model, tissue_mask=depth > 0)
    dwell = 1.0 / 25.0
    for i, pose in enumerate(poses):
        T = T_cam_tissue @ pose.T_tissue_probe
        tip, axis = T[:3, 3], T[:3, 2]
        counts = model.sample(model.rate(tip, axis, sources, elapsed_s=i * dwell), dwell, rng)
        seen_tip = tip + rng.normal(0.0, TIP_NOISE_MM, 3)
        seen_axis = axis + rng.normal(0.0, AXIS_NOISE_RAD, 3)
        seen_axis /= np.linalg.norm(seen_axis)
        distance, _ = march_ray(surface, seen_tip, seen_axis, 150.0)
        if math.isfinite(distance):
            gm.add_reading(counts, dwell, seen_tip, seen_axis, distance)
    spots = gm.hot_spots()
    errors = [min((float(np.linalg.norm(h.position_mm - p)) for h in spots), default=math.nan)
              for p in above]
    baseline = [_map_peak_near(gm, p) for p in above]
    false = sum(all(np.linalg.norm(h.position_mm - p) > FALSE_SPOT_MM for p in above)
                for h in spots)
    return errors, baseline, false


def _fmt(values: list[float]) -> str:
    v = np.asarray(values)
    ok = v[np.isfinite(v)]
    if len(ok) == 0:
        return "all missed"
    within = int(np.sum(ok <= 5.0))
    return (f"median {np.median(ok):4.1f}, max {ok.max():5.1f}, <=5 mm {within}/{len(v)}"
            + (f", missed {len(v) - len(ok)}" if len(ok) < len(v) else ""))


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8, help="Seeded scenes per protocol.")
    args = parser.parse_args()
    print(f"hot spots over {args.seeds} seeds; sources 2 MBq at 5 and 10 mm; error to the surface "
          "point above the source, mm (target <= 5)")
    print(f"{'protocol':<14} {'depth':>5}  {'hot spots':<44} {'baseline: map peak':<40}"
          f" false  s/scan")
    for protocol in PROTOCOLS:
        t0 = time.perf_counter()
        rows = [run_protocol(protocol, seed) for seed in range(args.seeds)]
        per_scan = (time.perf_counter() - t0) / args.seeds
        false = sum(r[2] for r in rows)
        for k, depth in enumerate((5, 10)):
            fit = [r[0][k] for r in rows]
            base = [r[1][k] for r in rows]
            tail = f" {false:5d}  {per_scan:6.1f}" if k == 0 else ""
            print(f"{protocol.name:<14} {depth:>3} mm  {_fmt(fit):<44} {_fmt(base):<40}{tail}")


if __name__ == "__main__":
    main()
