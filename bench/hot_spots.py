"""Hot-spot localisation on the phantom, by scan protocol, beside the map's peak as a baseline.

For each seed the phantom's tissue is seen by the left camera (its true depth map, the probe
out of view, is the surface); two 99mTc sources (2 MBq, 5 and 10 mm deep) lie under the sweep
where it passes most often: each scan is planned as the demo's (``plan_session``). The probe
follows ``sweep_trajectory``;
each frame gives one reading simulated from the true pose with the count model (Poisson), while
the map receives the pose with tracking noise (tip 0.3 mm, axis 0.5 degrees per axis, normal)
and the sensing distance marched on the surface. No images are rendered, so the protocols can
be long and many.

Protocols: ``demo`` is ``radioguide demo``'s session: an 8 s sweep leaning 40 degrees from
the normal (the working poses' limit), then the probe taken back to the two places where the
count rate (over 0.5 s, with the background reading as the floor) was highest, 3 s of a
10 mm rose about each (``count_guided_revisits``), the camera 115 mm from the patch (the
others: 100 mm); ``40deg 8s`` is its sweep alone;
``demo anywhere`` and ``40deg anywhere`` the same with the sources anywhere in the swept
patch (``scatter_sources``), not where the sweep passes most often: a sweep's lines may pass
either side of a source, which the map's peak alone then marks on the nearer line;
``60-70deg 8s`` the sweep leaning 60-70 degrees in nearly one direction (the demo's before),
``+fulcrum`` the same about a trocar 150 mm back; ``40deg 30s`` a 30 s scan leaning 40
degrees about the fulcrum; ``20deg 30s`` likewise at 20 degrees. The error is the distance
from the surface point above a source to the nearest hot spot (a miss counts as no hot spot);
false spots are hot spots more than 15 mm from every source. Hot spots are judged against a 10 s
background reading over the tissue farthest from the sources (as the demo takes it,
``measure_background``) and, beside it, against the background the map estimates from the scan.
The baseline is the peak of the map (the highest smoothed cell) within 25 mm of the source: what
the colour map alone shows. ``exact apart``: the largest distance, over the seeds, between the
hot spots of the map's bounded search (each fit on at most 400 readings and cells, as live and
in an hour's session) and those of the exact one (``fit_readings=None``), with the background
reading (target: 0.5 mm): ``live`` as the live refresh finds them (``second_pass=False``: the
first pass), ``final`` with the second pass (the sources the subtraction of the first pass's
finds), as at the end of a session (``exact_readings=0``: bounded, though a session this short
ends with the exact analysis).
Run:
``.venv/bin/python bench/hot_spots.py [--seeds N]``.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np

from radioguide.gamma import CountModel, GammaMap
from radioguide.gamma.grid_ops import smoothed
from radioguide.phantom.demo import DemoConfig, plan_session
from radioguide.phantom.scan import simulate_scan_map

TIP_NOISE_MM = 0.3
AXIS_NOISE_RAD = math.radians(0.5)
FALSE_SPOT_MM = 15.0
BASELINE_RADIUS_MM = 25.0


@dataclass(frozen=True)
class Protocol:
    """A scan: frames at 25 frames/s, the fulcrum distance, the lean (None: 60-70 degrees),
    the places revisited after it and the camera's distance from the patch."""

    name: str
    frames: int
    fulcrum_mm: float | None
    tilt_deg: float | None
    revisits: int = 0
    camera_mm: float = 100.0
    anywhere: bool = False


PROTOCOLS = (
    Protocol("demo", 200, None, 40.0, 2, 115.0),
    Protocol("demo anywhere", 200, None, 40.0, 2, 115.0, anywhere=True),
    Protocol("40deg 8s", 200, None, 40.0, 0, 115.0),
    Protocol("40deg anywhere", 200, None, 40.0, 0, 115.0, anywhere=True),
    Protocol("60-70deg 8s", 200, None, None),
    Protocol("+fulcrum", 200, 150.0, None),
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


@dataclass(frozen=True)
class ScanResult:
    """Errors per source (mm, NaN: missed) and false spots of one scan.

    ``reading``: hot spots against a 10 s background reading over normal tissue;
    ``median``: against the map's median; ``baseline``: the map's peak near each source.
    """

    reading: list[float]
    median: list[float]
    baseline: list[float]
    false_reading: int
    false_median: int
    exact_apart_mm: float  # the bounded search's spots to the exact search's (background reading)
    live_apart_mm: float  # the same for the live refresh's first pass (second_pass=False)


def _score(spots: list, above: np.ndarray) -> tuple[list[float], int]:
    errors = [min((float(np.linalg.norm(h.position_mm - p)) for h in spots), default=math.nan)
              for p in above]
    false = sum(all(np.linalg.norm(h.position_mm - p) > FALSE_SPOT_MM for p in above)
                for h in spots)
    return errors, false


def _apart(spots: list, others: list) -> float:
    """The largest distance from a spot of either list to the nearest of the other's, mm."""
    if not spots and not others:
        return 0.0
    return max(min((float(np.linalg.norm(a.position_mm - b.position_mm)) for b in there),
                   default=math.inf)
               for here, there in ((spots, others), (others, spots)) for a in here)


def run_protocol(protocol: Protocol, seed: int) -> ScanResult:
    """Hot spots of one seeded scan, against both backgrounds, and the baseline."""
    model = CountModel()
    session = plan_session(DemoConfig(frames=protocol.frames, seed=seed,
                                      camera_distance_mm=protocol.camera_mm,
                                      fulcrum_mm=protocol.fulcrum_mm,
                                      probe_tilt_deg=protocol.tilt_deg,
                                      revisits=protocol.revisits,
                                      sources_anywhere=protocol.anywhere), model)
    noise = np.random.default_rng([seed, 7])  # the tracking noise
    gm = simulate_scan_map(session.scene, session.poses, model, noise, 1.0 / 25.0, TIP_NOISE_MM,
                           AXIS_NOISE_RAD, session.counts)
    above = session.above_mm
    median, false_median = _score(gm.hot_spots(), above)
    baseline = [_map_peak_near(gm, p) for p in above]
    gm.background_cps = session.background_cps
    spots = gm.hot_spots()
    reading, false_reading = _score(spots, above)
    apart = _apart(gm.hot_spots(exact_readings=0), gm.hot_spots(fit_readings=None))
    live = _apart(gm.hot_spots(second_pass=False),
                  gm.hot_spots(second_pass=False, fit_readings=None))
    return ScanResult(reading, median, baseline, false_reading, false_median, apart, live)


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
    print(f"{'protocol':<15} {'depth':>5}  {'hot spots, background reading':<44} "
          f"{'hot spots, background from the scan':<44} {'baseline: map peak':<40}"
          f" false r/s  s/scan  exact apart: live, final")
    for protocol in PROTOCOLS:
        t0 = time.perf_counter()
        rows = [run_protocol(protocol, seed) for seed in range(args.seeds)]
        per_scan = (time.perf_counter() - t0) / args.seeds
        false = f"{sum(r.false_reading for r in rows)} / {sum(r.false_median for r in rows)}"
        for k, depth in enumerate((5, 10)):
            cells = [_fmt([getattr(r, name)[k] for r in rows])
                     for name in ("reading", "median", "baseline")]
            apart = max(r.exact_apart_mm for r in rows)
            live = max(r.live_apart_mm for r in rows)
            tail = (f" {false:>9}  {per_scan:6.1f}  {live:6.2f}, {apart:5.2f} mm" if k == 0
                    else "")
            print(f"{protocol.name:<15} {depth:>3} mm  {cells[0]:<44} {cells[1]:<44} "
                  f"{cells[2]:<40}{tail}")


if __name__ == "__main__":
    main()
