"""Soak: ``radioguide run`` on a looping virtual stereo camera for a set time (issue 20).

A phantom session (``radioguide sim video``) is played as a stereo camera that starts again at
its end (``--loop``), paced at its frame rate, for ``--minutes`` (default 10). Every minute the
process's resident memory (RSS), open file descriptors and threads are read from ``/proc``,
with the frames processed so far (lines of the session's ``frames.jsonl``, still under its
temporary name). At the end: frames processed and dropped from ``summary.json``, and the RSS
growth from the end of the first minute (warm-up: models, first surface) to the end, beside
the 5 % budget.

Run: ``.venv/bin/python bench/soak.py [--minutes 10] [--width 640 --height 512]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _proc(pid: int) -> tuple[float, int, int]:
    """RSS (MiB), open file descriptors and threads of a process."""
    status = Path(f"/proc/{pid}/status").read_text().splitlines()
    fields = dict(line.split(":", 1) for line in status if ":" in line)
    rss_mib = int(fields["VmRSS"].split()[0]) / 1024.0
    return rss_mib, len(os.listdir(f"/proc/{pid}/fd")), int(fields["Threads"])


def _frames_so_far(out: Path) -> int:
    for p in out.glob(".frames.*"):
        try:
            return sum(1 for _ in p.open("rb"))
        except OSError:
            return 0
    return 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=512)
    parser.add_argument("--video-frames", type=int, default=100)
    parser.add_argument("--every-s", type=float, default=60.0, help="Sampling interval.")
    args = parser.parse_args()
    cli = [sys.executable, "-c", "from radioguide.cli import main; main()"]
    root = Path(tempfile.mkdtemp(prefix="radioguide-soak-"))
    video = root / "video"
    subprocess.run([*cli, "sim", "video", "--frames", str(args.video_frames), "--width",
                    str(args.width), "--height", str(args.height), "--out", str(video)],
                   check=True, capture_output=True)
    subprocess.run([*cli, "marker", "print", "--out", str(root / "marker")], check=True,
                   capture_output=True)
    out = root / "live"
    duration = 60.0 * args.minutes
    cmd = [*cli, "run", "--camera", str(video / "left.mp4"), "--camera-right",
           str(video / "right.mp4"), "--loop", "--calib", str(video / "calibration.yaml"),
           "--marker", str(root / "marker" / "marker.json"), "--duration", str(duration),
           "--no-display", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    rows = []
    print(f"soak: {args.width} x {args.height} stereo at the video's rate, "
          f"{args.minutes:g} min, sampled every {args.every_s:g} s")
    print("| t (s) | RSS (MiB) | open fds | threads | frames processed |")
    print("|---|---|---|---|---|")
    next_t = args.every_s
    while proc.poll() is None:
        time.sleep(0.5)
        t = time.monotonic() - t0
        if t >= next_t and proc.poll() is None:
            try:
                rss, fds, threads = _proc(proc.pid)
            except (OSError, KeyError):
                break
            rows.append((t, rss, fds, threads))
            print(f"| {t:.0f} | {rss:.1f} | {fds} | {threads} | {_frames_so_far(out)} |",
                  flush=True)
            next_t += args.every_s
    _, err = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"run failed ({proc.returncode}): {err[-2000:]}")
    summary = json.loads((out / "summary.json").read_text())
    print(f"\nframes processed {summary['frames_processed']}, dropped "
          f"{summary['frames_dropped']} ({100 * summary['drop_rate']:.1f} %; "
          f"{summary['end_reason']}); latency median {summary['latency_ms']['median']:.0f} ms, "
          f"p95 {summary['latency_ms']['p95']:.0f} ms")
    if len(rows) >= 2:
        first, last = rows[0][1], rows[-1][1]
        growth = 100.0 * (last - first) / first
        print(f"RSS growth after the first sample: {first:.1f} -> {last:.1f} MiB = "
              f"{growth:+.2f} % (budget +5 %: {'met' if growth < 5.0 else 'NOT met'}); "
              f"fds {rows[0][2]} -> {rows[-1][2]}, threads {rows[0][3]} -> {rows[-1][3]}")


if __name__ == "__main__":
    main()
