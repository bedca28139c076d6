"""A whole operation's gamma map: cost against session length (issue 25, section 1).

No rendering: a tilted tissue plane 120-190 mm from a 1280 x 720 camera (f = 1000 px, the map's
cells every 4 px: 320 x 180), three scan sites each with a 2 MBq source 6 mm deep, and a probe
that scans one site after the other (20 minutes each for 60 minutes), its tip wandering
smoothly within 20 mm of the site 20-30 mm above the tissue, the axis up to 30 degrees from the
normal. Every reading (25 per second, 40 ms) is drawn from the count model (Poisson) at the true
pose; the sensing distance is the exact ray-plane distance. The map gets the readings as the
pipeline gives them (``add_reading``) and the live hot-spot refresh
(``hot_spots(second_pass=False)``, what the pipeline calls every ``hot_every`` = 10 frames) is
timed every 10 readings all session long (p99 and max between checkpoints); the first pass of
``GammaMap.hot_spots`` as today's code computes it (``fit_readings=None``: every reading and
cell in each fit; timed twice) beside the bounded one, and how far apart their hot spots are;
the end-of-session analysis (``rebuild`` and the second pass, as ``ArPipeline.finish``) at the
checkpoints up to ``--final-until`` minutes, on the surface the readings were spread on and
after a refined surface moved every cell. Memory: bytes the map holds per reading.

Run: ``.venv-core/bin/python bench/long_session.py [--minutes 60] [--final-until 15]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from radioguide.gamma import CountModel, GammaMap
from radioguide.gamma.counts import SourceInCamera
from radioguide.geometry.camera import PinholeCamera
from radioguide.surface.depth_map import SurfaceEstimate

RATE_HZ = 25.0
DWELL_S = 1.0 / RATE_HZ
CHECKPOINTS_MIN = (1, 5, 15, 30, 60)
HOT_EVERY = 10  # PipelineConfig.hot_every


def _plane(width: int = 1280, height: int = 720, f: float = 1000.0
           ) -> tuple[SurfaceEstimate, np.ndarray, float]:
    """A plane n . p = c seen by the camera: its depth map, n (towards the camera) and c."""
    cam = PinholeCamera(np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]]),
                        width, height)
    n = np.array([0.25, 0.1, -1.0])
    n /= np.linalg.norm(n)
    c = float(n @ np.array([0.0, 0.0, 150.0]))
    us, vs = np.meshgrid(np.arange(width), np.arange(height))
    rays = np.stack([(us - width / 2) / f, (vs - height / 2) / f, np.ones_like(us, float)], -1)
    depth = (c / (rays @ n)).astype(np.float32)
    return SurfaceEstimate(depth, cam, "plane"), n, c


class Scan:
    """The probe's wandering over three sites, one reading at a time (seeded)."""

    def __init__(self, normal: np.ndarray, offset: float, minutes: float, seed: int = 0) -> None:
        self.n, self.c = normal, offset
        self.rng = np.random.default_rng(seed)
        on_plane = [np.array([x, y, 0.0]) for x, y in ((-40.0, -15.0), (10.0, 20.0),
                                                       (45.0, -10.0))]
        self.sites = [p + (self.c - self.n @ p) / self.n[2] * np.array([0, 0, 1.0])
                      for p in on_plane]
        self.per_site = minutes * 60.0 * RATE_HZ / len(self.sites)
        self.model = CountModel()
        self.sources = [SourceInCamera(s - 6.0 * self.n, 6.0, 2.0, self.n) for s in self.sites]
        self.k = 0
        self.offset = np.zeros(2)  # the tip's wander in the plane, mm
        self.lean = np.zeros(2)  # the axis's lean, radians
        u = np.cross(self.n, [0.0, 1.0, 0.0])
        self.u = u / np.linalg.norm(u)
        self.v = np.cross(self.n, self.u)

    def reading(self) -> tuple[int, np.ndarray, np.ndarray, float]:
        """(counts, tip, axis, sensing distance) of the next reading."""
        site = self.sites[min(int(self.k / self.per_site), len(self.sites) - 1)]
        self.k += 1
        self.offset = 0.995 * self.offset + self.rng.normal(0.0, 0.6, 2)
        self.offset *= min(1.0, 20.0 / max(float(np.linalg.norm(self.offset)), 1e-9))
        self.lean = 0.99 * self.lean + self.rng.normal(0.0, 0.02, 2)
        self.lean *= min(1.0, math.radians(30.0) / max(float(np.linalg.norm(self.lean)), 1e-9))
        height = 25.0 + 5.0 * math.sin(self.k / 200.0)
        aim = site + self.offset[0] * self.u + self.offset[1] * self.v
        axis = -self.n + math.tan(self.lean[0]) * self.u + math.tan(self.lean[1]) * self.v
        axis /= np.linalg.norm(axis)
        tip = aim - height * axis
        distance = (self.c - self.n @ tip) / (self.n @ axis)
        rate = self.model.rate(tip, axis, self.sources)
        return self.model.sample(rate, DWELL_S, self.rng), tip, axis, float(distance)


def _timed(fn) -> float:  # noqa: ANN001 - a bench helper
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run(minutes: float, final_until: float) -> list[dict[str, float]]:
    surface, n, c = _plane()
    # the same plane a micrometre nearer: a refined surface that moves every cell, so that
    # the end-of-session analysis spreads every reading again (as ArPipeline.finish does
    # after a session whose surface was refined)
    nudged = SurfaceEstimate(surface.depth - np.float32(1e-3), surface.camera, "plane")
    scan = Scan(n, c, minutes)
    gmap = GammaMap(surface, CountModel(), 4, background_cps=CountModel().background_cps)
    rows = []
    add_times: list[float] = []
    moved = False  # whether the cells are on the nudged surface
    for minute in [m for m in CHECKPOINTS_MIN if m <= minutes]:
        target = int(minute * 60 * RATE_HZ)
        live: list[float] = []  # every refresh since the last checkpoint, as the pipeline's
        while gmap.n_readings < target:
            counts, tip, axis, dist = scan.reading()
            t0 = time.perf_counter()
            gmap.add_reading(counts, DWELL_S, tip, axis, dist)
            add_times.append(time.perf_counter() - t0)
            if gmap.n_readings % HOT_EVERY == 0:
                live.append(_timed(lambda: gmap.hot_spots(2.0, 1e-3, second_pass=False)))
        held = gmap.n_readings
        exact = [_timed(lambda: gmap.hot_spots(2.0, 1e-3, second_pass=False, fit_readings=None))
                 for _ in range(2)]  # the exact search is slow: twice
        spots = gmap.hot_spots(2.0, 1e-3, second_pass=False)
        spots_exact = gmap.hot_spots(2.0, 1e-3, second_pass=False, fit_readings=None)
        agree = max((min(float(np.linalg.norm(a.position_mm - b.position_mm))
                         for b in spots_exact) for a in spots), default=math.nan)
        per_reading = gmap.readings_nbytes / gmap.n_readings
        final = final_moved = math.nan
        if minute <= final_until:
            def analysis() -> None:
                gmap.rebuild()
                gmap.hot_spots(2.0, 1e-3)
            final = _timed(analysis)  # the surface never moved: no reading to spread again
            moved = not moved
            gmap.update_surface(nudged if moved else surface)
            final_moved = _timed(analysis)
        # the surface above each source scanned so far to its nearest hot spot
        visited = scan.sites[:min(len(scan.sites), 1 + int(held // scan.per_site))]
        near = [min((float(np.linalg.norm(site - sp.position_mm)) for sp in spots),
                    default=math.inf) for site in visited]
        rows.append({"minute": minute, "readings": held,
                     "add_ms": 1e3 * float(np.mean(add_times[-1000:])),
                     "hot_ms_p99": 1e3 * float(np.percentile(live, 99)),
                     "hot_ms_max": 1e3 * float(np.max(live)),
                     "hot_ms_mean": 1e3 * float(np.mean(live)),
                     "hot_exact_ms": 1e3 * float(np.median(exact)),
                     "agree_mm": agree, "bytes": per_reading, "final_s": final,
                     "final_moved_s": final_moved, "spots": len(spots), "sites_mm": max(near)})
        print(f"  minute {minute}: {rows[-1]}", flush=True)
    return rows


def others(minutes: float) -> list[str]:
    """What else a session holds as it runs, each measured the way the session grows it.

    Keyframes: a ``FrameAnchor`` on a textured plane, one keyframe a minute (the pipeline
    adds one when half the last one's matches are gone); OpenIGTLink: a client that connects
    and never reads, sent one frame's transform per reading (25 /s), the server's queue;
    per-frame records go to frames.jsonl as they come (nothing kept), and what a live session
    keeps a frame, its latency (a float in a list, ~32 bytes: 2.9 MB an hour), is not timed.
    """
    import socket

    import cv2
    from pyigtl.messages import TransformMessage

    from radioguide.gamma.anchoring import FrameAnchor
    from radioguide.igtl import IgtlServer

    rng = np.random.default_rng(1)
    texture = cv2.GaussianBlur((rng.random((720, 1280)) * 255).astype(np.uint8), (0, 0), 2.0)
    rgb = np.dstack([texture] * 3)
    surface, _, _ = _plane()
    anchor = FrameAnchor(rgb, surface)
    lines = []
    held = [len(anchor._xyz)]  # noqa: SLF001 - the features the anchor holds
    for _ in range(int(minutes)):
        anchor.add_view(rgb, surface, np.eye(4))
        held.append(len(anchor._xyz))  # noqa: SLF001
    lines.append(f"keyframes: features held after 0 / 1 / {int(minutes)} keyframes "
                 f"{held[0]} / {held[1]} / {held[-1]} (at most the reference's and 4 "
                 "keyframes' 2000 each)")
    server = IgtlServer(port=0)
    client = socket.create_connection(("127.0.0.1", server.port))
    client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    while server.n_clients == 0:
        time.sleep(0.01)
    n = int(minutes * 60 * RATE_HZ)
    for k in range(n):
        server.send([TransformMessage(np.eye(4), timestamp=k / RATE_HZ, device_name="Probe")])
    queued = max(len(c.queue) for c in server._clients)  # noqa: SLF001 - the queue's length
    lines.append(f"OpenIGTLink, a client that never reads: {n} messages sent, {queued} queued "
                 f"(at most {server.max_queue}), {server.dropped} dropped")
    client.close()
    server.close()
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--final-until", type=float, default=15.0,
                        help="time the end-of-session analysis at checkpoints up to this")
    args = parser.parse_args()
    rows = run(args.minutes, args.final_until)
    extra = others(args.minutes)
    head = (f"{'minute':>6} {'readings':>9} {'add_reading':>12} {'refresh p99 / max':>18} "
            f"{'exact (baseline)':>17} {'apart':>8} {'gamma/frame mean, p99':>22} "
            f"{'bytes/reading':>14} "
            f"{'final':>7} {'final, moved':>13} {'sources':>8}")
    print(head)
    for r in rows:
        # the gamma stage per frame: a reading, and a hot-spot refresh every HOT_EVERY frames
        # (the refresh's mean, and its p99 as if every refresh took that)
        stage = r["add_ms"] + r["hot_ms_mean"] / HOT_EVERY
        stage_p99 = r["add_ms"] + r["hot_ms_p99"] / HOT_EVERY
        print(f"{r['minute']:>6.0f} {r['readings']:>9d} {r['add_ms']:>9.2f} ms "
              f"{r['hot_ms_p99']:>8.1f} / {r['hot_ms_max']:>5.1f} ms "
              f"{r['hot_exact_ms']:>14.1f} ms "
              f"{r['agree_mm']:>5.2f} mm {stage:>9.2f}, {stage_p99:>5.2f} ms {r['bytes']:>14.0f} "
              f"{r['final_s']:>5.1f} s {r['final_moved_s']:>11.1f} s {r['sites_mm']:>5.1f} mm")
    print("refresh: the live hot-spot update every 10 readings since the previous checkpoint; "
          "target p99 <= 20 ms at every point; gamma stage at minute 60 within 1.5x of minute "
          "1; final analysis (rebuild and second pass) <= 3 s, with a surface that never moved "
          "and one refined at the end (every reading spread again); same hot spots as the exact "
          "computation (apart: largest distance, mm); sources: the farthest of the scanned "
          "sites from its nearest hot spot, mm (the demo's target: 5)")
    print("what else the session holds:")
    for line in extra:
        print(f"  {line}")


if __name__ == "__main__":
    main()
