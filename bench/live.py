"""A live dry run at the video's pace: counts over TCP, the web view, then the replay (issue 22).

For each size (default 1280 x 720 and 640 x 512): ``radioguide demo`` makes a phantom session
and its inputs (left/right mp4, calibration, marker, counts.csv, truth.json); the two videos
become one side-by-side stream that ``radioguide run --camera ... --side-by-side
--camera-preload`` plays as a virtual stereo camera at 25 frames/s. It is decoded into memory
first: a capture card's frames cost the session only their colour conversion, not a video
decoder's ~14 ms per 2560 x 720 frame on these two cores. A probe bridge on 127.0.0.1 serves
the session's counts over TCP at 10 readings/s (each reading the sum of its 100 ms of the
demo's counts), paced from its first connection. The live session serves its web view
(``--web``). Then ``radioguide run --replay`` redoes the recording. Printed beside each
figure: its target, and the offline run of the same session (the demo) as baseline.

Before it, the same session runs in the worst case this machine can give it: the camera
decodes its file during the session (no ``--camera-preload``) and a headless Chromium on the
same two cores watches the web view (its screenshot, where Chromium exists, is taken mid-run).

Figures: frames processed (of those captured) and capture-to-overlay latency p95, in both
runs; readings sent / received / recorded in counts.csv; each source's distance to the
nearest hot spot (live and offline); the replay's largest pose / sensing-point difference and
count mismatches.

Run: ``.venv-core/bin/python bench/live.py [--sizes 1280x720,640x512] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import numpy as np

RADIOGUIDE = [sys.executable, "-m", "radioguide.cli.main"]


def _side_by_side(folder: Path) -> Path:
    left, right = cv2.VideoCapture(str(folder / "left.mp4")), cv2.VideoCapture(
        str(folder / "right.mp4"))
    out = folder / "sbs.avi"
    writer = None
    while True:
        ok_l, a = left.read()
        ok_r, b = right.read()
        if not (ok_l and ok_r):
            break
        if writer is None:  # lossless: the stereo pair is not degraded twice
            writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"HFYU"), 25.0,
                                     (2 * a.shape[1], a.shape[0]))
        writer.write(np.hstack([a, b]))
    assert writer is not None
    writer.release()
    return out


class ProbeBridge:
    """Serves ``time,counts,dwell`` lines at 10 readings/s from the first connection on."""

    def __init__(self, counts_csv: Path, rate_hz: float = 10.0) -> None:
        rows = [ln.split(",") for ln in counts_csv.read_text().splitlines()[1:]]
        t = np.array([float(r[0]) for r in rows])
        c = np.array([int(r[1]) for r in rows])
        self.dwell = 1.0 / rate_hz
        bins = np.floor(t / self.dwell + 1e-9).astype(int)
        self.readings = np.bincount(bins, weights=c).astype(int)
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(1)
        self.port = self.sock.getsockname()[1]
        self.sent = 0
        self.started_wall: float | None = None
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        conn, _ = self.sock.accept()
        start = time.perf_counter()
        self.started_wall = time.time()
        with conn:
            for k, n in enumerate(self.readings):
                time.sleep(max(0.0, start + (k + 1) * self.dwell - time.perf_counter()))
                try:
                    conn.sendall(f"{(k + 1) * self.dwell:.3f},{n},{self.dwell}\n".encode())
                except OSError:
                    return
                self.sent += 1
            time.sleep(1.0)  # let the last readings in before the link closes


def _nearest(hot: list[dict], sources: np.ndarray) -> list[float]:
    pts = np.array([h["position_mm"] for h in hot]).reshape(-1, 3)
    return [float(np.min(np.linalg.norm(pts - s, axis=1))) if len(pts) else float("inf")
            for s in sources]


def _screenshot(url: str, path: Path) -> bool:
    chromium = shutil.which("chromium")
    if chromium is None:
        return False
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu",
                        "--no-first-run", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync",
                        f"--user-data-dir={profile}", "--window-size=1700,800",
                        "--virtual-time-budget=3000", f"--screenshot={path}", url],
                       capture_output=True, timeout=60, check=False)
    return path.is_file()


def _frames(path: Path) -> list[dict]:
    return [json.loads(ln) for ln in path.read_text().splitlines()]


def bench_size(width: int, height: int, root: Path) -> dict[str, object]:
    demo = root / f"demo_{width}x{height}"
    subprocess.run([*RADIOGUIDE, "demo", "--width", str(width), "--height", str(height),
                    "--out", str(demo), "--overwrite"], check=True, capture_output=True)
    offline = json.loads((demo / "summary.json").read_text())
    truth = json.loads((demo / "truth.json").read_text())
    sources = np.array([s["surface_above_mm"] for s in truth["sources"]])
    sbs = _side_by_side(demo)
    bridge = ProbeBridge(demo / "counts.csv")
    live = root / f"live_{width}x{height}"
    port = 18765 + width % 1000

    def command(bridge_port: int, out: Path) -> list[str]:
        return [*RADIOGUIDE, "run", "--camera", str(sbs), "--side-by-side", "--calib",
                str(demo / "calibration.yaml"), "--marker", str(demo / "marker" / "marker.json"),
                "--counts", f"tcp://127.0.0.1:{bridge_port}?format=time,counts,dwell",
                "--background-cps", str(offline["background_reading_cps"]), "--no-display",
                "--web", "--web-port", str(port), "--out", str(out), "--overwrite"]

    # the worst case first: the camera decodes its file during the session and a browser on
    # this machine watches the web view (its screenshot taken mid-run)
    watched = root / f"live_watched_{width}x{height}"
    proc = subprocess.Popen(command(ProbeBridge(demo / "counts.csv").port, watched),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(12.0)
    shot = root / f"web_{width}x{height}.png"
    shot_ok = _screenshot(f"http://127.0.0.1:{port}/", shot)
    _, err = proc.communicate(timeout=600)
    if proc.returncode:
        raise SystemExit(f"live run failed: {err}")
    decoded = json.loads((watched / "summary.json").read_text())
    # the measured run: frames as from a capture card, the web view served, nobody watching
    subprocess.run([*command(bridge.port, live), "--camera-preload"], check=True,
                   capture_output=True)
    summary = json.loads((live / "summary.json").read_text())
    rows = (live / "counts.csv").read_text().splitlines()[1:]
    captured_wall = _frames(live / "frames.jsonl")[0]["capture_time"]
    replay = root / f"replay_{width}x{height}"
    subprocess.run([*RADIOGUIDE, "run", "--replay", str(live), "--out", str(replay),
                    "--overwrite"], check=True, capture_output=True)
    a, b = _frames(live / "frames.jsonl"), _frames(replay / "frames.jsonl")
    pose = max(float(np.nanmax(np.abs(np.array(x["T_cam_probe"], float)
                                      - np.array(y["T_cam_probe"], float)), initial=0.0))
               for x, y in zip(a, b, strict=True))
    point = max(float(np.nanmax(np.abs(np.array(x["point_cam_mm"], float)
                                       - np.array(y["point_cam_mm"], float)), initial=0.0))
                for x, y in zip(a, b, strict=True))
    live_hot = summary["hot_spots"]
    return {
        "size": f"{width}x{height}", "processed": summary["frames_processed"],
        "captured": summary["frames_processed"] + summary["frames_dropped"],
        "p95_ms": summary["latency_ms"]["p95"], "median_ms": summary["latency_ms"]["median"],
        "decoding_processed": decoded["frames_processed"],
        "decoding_captured": decoded["frames_processed"] + decoded["frames_dropped"],
        "decoding_p95_ms": decoded["latency_ms"]["p95"],
        "offline_fps": offline["pipeline_fps"], "sent": bridge.sent,
        "received": summary["counts"]["readings"], "recorded": len(rows),
        "bridge_lead_ms": 1000.0 * (captured_wall - (bridge.started_wall or captured_wall)),
        "hot_live_mm": _nearest(live_hot, sources),
        "hot_offline_mm": [s["nearest_hot_spot_mm"] for s in offline["sources"]],
        "replay_frames": (len(a), len(b)), "replay_pose_max": pose,
        "replay_point_mm_max": point,
        "replay_count_mismatch": sum(x["counts"] != y["counts"] for x, y in zip(a, b,
                                                                                strict=True)),
        "screenshot": str(shot) if shot_ok else "no chromium"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1280x720,640x512")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="bench_live_"))
    root.mkdir(parents=True, exist_ok=True)
    results = [bench_size(*map(int, s.split("x")), root) for s in args.sizes.split(",")]
    print(f"{'figure':<44}{'target':>14}" + "".join(f"{r['size']:>22}" for r in results))

    def row(name: str, target: str, values: list[str]) -> None:
        print(f"{name:<44}{target:>14}" + "".join(f"{v:>22}" for v in values))

    row("frames processed / captured", ">= 90 %",
        [f"{r['processed']}/{r['captured']} ({r['processed'] / r['captured']:.0%})"
         for r in results])
    row("capture-to-overlay latency median / p95", "p95 <= 150 ms",
        [f"{r['median_ms']:.0f} / {r['p95_ms']:.0f} ms" for r in results])
    row("  camera decoding, browser watching: / p95", "",
        [f"{r['decoding_processed']}/{r['decoding_captured']} "
         f"({r['decoding_processed'] / r['decoding_captured']:.0%}) "
         f"{r['decoding_p95_ms']:.0f} ms" for r in results])
    row("offline pipeline (the demo, baseline)", "",
        [f"{r['offline_fps']:.1f} frames/s" for r in results])
    row("readings sent / received / in counts.csv", "none lost",
        [f"{r['sent']}/{r['received']}/{r['recorded']}" for r in results])
    row("bridge start before the first frame", "",
        [f"{r['bridge_lead_ms']:.0f} ms" for r in results])
    row("sources to nearest hot spot, live", "<= 5 mm",
        [" / ".join(f"{d:.1f}" for d in r["hot_live_mm"]) + " mm" for r in results])
    row("  the same, offline (demo, baseline)", "",
        [" / ".join(f"{d:.1f}" for d in r["hot_offline_mm"]) + " mm" for r in results])
    row("replay: frames live / replayed", "equal",
        [f"{r['replay_frames'][0]}/{r['replay_frames'][1]}" for r in results])
    row("replay: max |dT_cam_probe|, |d point|", "float noise",
        [f"{r['replay_pose_max']:.1e} / {r['replay_point_mm_max']:.1e} mm" for r in results])
    row("replay: frames with other counts", "0",
        [str(r["replay_count_mismatch"]) for r in results])
    print(f"outputs and web-view screenshots in {root}")


if __name__ == "__main__":
    main()
