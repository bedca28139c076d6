"""Two scan sites 150 mm apart on the phantom, the camera panning between them (issue 25 §2).

``radioguide.phantom.two_sites``: site A scanned (100 frames), the camera pans to site B (120
frames), B scanned, the camera pans back and A is scanned again (30); a 2 MBq source 5 mm under
each site; 480 x 384, ``camera_moves``. The map that grows with the explored tissue
(``grow_map``, the default) beside the reference view's map alone (the baseline, seed 0), in
the same run. Figures in mm against the
phantom's truth: each source's surface point to the nearest final hot spot; the registration's
error at the sensing point (median / p90 / max over the frames with one); back at A, site A's
hot spot as drawn against where it should be (median / max); at B, B's hot spot as the view
draws it against its source (median). Run: ``.venv-core/bin/python bench/two_sites.py``
(``--scan-frames 250``: 10 s scans instead of 4 s).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from radioguide.phantom.two_sites import TwoSiteConfig, run_two_sites


def _fmt(values: np.ndarray, *stats: str) -> str:
    if not len(values):
        return "none"
    table = {"median": np.median, "p90": lambda v: np.percentile(v, 90), "max": np.max}
    return " / ".join(f"{table[s](values):.2f}" for s in stats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4, help="Seeded scenes (the baseline: 0).")
    parser.add_argument("--scan-frames", type=int, default=TwoSiteConfig.scan_frames,
                        help="Frames of each site's scan (25 a second).")
    args = parser.parse_args()
    print(f"{'seed':>4} {'map':<26} {'source A':>9} {'source B':>9} "
          f"{'registration med/p90/max':>26} {'loop med/max':>14} {'B as drawn':>11} "
          f"{'patches':>8} {'s':>6}")
    runs = [(0, "reference view (baseline)", False)] + [
        (seed, "grows with the tissue", True) for seed in range(args.seeds)]
    for seed, name, grow in runs:
        t0 = time.perf_counter()
        r = run_two_sites(TwoSiteConfig(seed=seed, grow_map=grow, scan_frames=args.scan_frames))
        a, b = r.source_errors_mm
        print(f"{seed:>4} {name:<26} {a:>9.2f} {b:>9.2f} "
              f"{_fmt(r.registration_mm, 'median', 'p90', 'max'):>26} "
              f"{_fmt(r.loop_mm, 'median', 'max'):>14} {_fmt(r.drawn_b_mm, 'median'):>11} "
              f"{r.n_patches:>8d} {time.perf_counter() - t0:>6.1f}")
    print("targets (issue 25): both sources within 5 mm; back at A the map drawn within 2 mm")


if __name__ == "__main__":
    main()
