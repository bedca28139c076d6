"""The AR pipeline on a live camera: newest frame first, latency measured, drops shown.

Each loop takes the newest captured frame (what arrived while the previous one was processed
is dropped, counted, and shown in the overlay), runs the pipeline, stamps the AR view with the
capture-to-overlay latency and the drop count, and writes the raw input and the AR view to
disk. The latency is measured from the capture time stamp to the finished overlay.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.live.capture import StereoCamera
from radioguide.pipeline.session import ArPipeline, FrameOutput
from radioguide.utils.atomic import atomic_path
from radioguide.utils.jsonio import dumps_clean

__all__ = ["LiveStats", "display_available", "run_live"]


@dataclass
class LiveStats:
    """What a live session did.

    Attributes:
        processed: Frames run through the pipeline.
        dropped: Captured frames skipped because the pipeline was busy.
        latency_ms: Capture-to-overlay latency of each processed frame.
        detected: Frames with the probe detected.
        end_reason: Why the session ended.
        written: Files written.
    """

    processed: int = 0
    dropped: int = 0
    latency_ms: list[float] = field(default_factory=list)
    detected: int = 0
    end_reason: str = ""
    written: list[Path] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """Plain values for ``summary.json``."""
        lat = np.asarray(self.latency_ms) if self.latency_ms else np.full(1, np.nan)
        total = self.processed + self.dropped
        return {"frames_processed": self.processed, "frames_dropped": self.dropped,
                "drop_rate": self.dropped / total if total else 0.0,
                "latency_ms": {"median": float(np.median(lat)),
                               "p95": float(np.percentile(lat, 95)), "max": float(np.max(lat))},
                "detected": self.detected, "end_reason": self.end_reason}


def display_available() -> bool:
    """Whether OpenCV can open a window here (a GUI build and a display)."""
    import os

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    return "GUI: NONE" not in cv2.getBuildInformation().replace("  ", " ")


def _stamp(image: NDArray[np.uint8], latency_ms: float, dropped: int) -> None:
    text = f"LIVE  {latency_ms:5.0f} ms  dropped {dropped}"
    colour = (255, 255, 255) if dropped == 0 else (255, 190, 0)
    h = image.shape[0]
    cv2.putText(image, text, (10, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3,
                cv2.LINE_AA)
    cv2.putText(image, text, (10, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1,
                cv2.LINE_AA)


def run_live(camera: StereoCamera, pipeline: ArPipeline, out: Path,
             max_frames: int | None = None, duration_s: float | None = None,
             on_frame: Callable[[FrameOutput, float], None] | None = None,
             display: bool = False, frame_timeout_s: float = 2.0) -> LiveStats:
    """Run until the camera ends, ``max_frames`` are processed, time is up, or Ctrl-C.

    Args:
        camera: The started camera.
        pipeline: The AR pipeline (``draw`` on).
        out: Output folder: ``input_left.mp4`` (and ``input_right.mp4``), ``ar.mp4``,
            ``frames.jsonl``; each renamed into place when the session ends, however it ends.
        max_frames: Stop after this many processed frames.
        duration_s: Stop after this many seconds.
        on_frame: Called with each output and its capture time (e.g. OpenIGTLink streaming).
        display: Show the AR view in a window.
        frame_timeout_s: A camera silent this long has stopped.

    Returns:
        The session's statistics.
    """
    stats = LiveStats()
    w, h = camera.size
    fourcc = cv2.VideoWriter_fourcc(*"mp4v")
    fps = camera.left.fps
    start = time.perf_counter()
    start_wall = time.time()
    names = ["input_left.mp4", "ar.mp4", "frames.jsonl"] + (
        ["input_right.mp4"] if camera.stereo else [])
    with ExitStack() as stack:
        tmp = {n: stack.enter_context(atomic_path(out / n)) for n in names}
        writers = {}
        for n in names:
            if n.endswith(".mp4"):
                writers[n] = cv2.VideoWriter(str(tmp[n]), fourcc, fps, (w, h))
                stack.callback(writers[n].release)
        fh = stack.enter_context(open(tmp["frames.jsonl"], "w", encoding="utf-8"))  # noqa: SIM115
        last = -1
        try:
            while max_frames is None or stats.processed < max_frames:
                if duration_s is not None and time.perf_counter() - start > duration_s:
                    stats.end_reason = f"duration of {duration_s:g} s reached"
                    break
                got = camera.newest(last, frame_timeout_s)
                if got is None:
                    stats.end_reason = camera.end_reason or "the camera stopped"
                    break
                frame, right = got
                skipped = frame.index - last - 1 if last >= 0 else 0
                stats.dropped += max(0, skipped)
                last = frame.index
                o = pipeline.process(frame.rgb, right, frame.capture_time - start_wall)
                latency = 1000.0 * (time.perf_counter() - frame.capture_monotonic)
                image = o.image if o.image is not None else frame.rgb.copy()
                _stamp(image, latency, stats.dropped)
                stats.latency_ms.append(latency)
                stats.processed += 1
                stats.detected += o.track.detected
                writers["input_left.mp4"].write(np.ascontiguousarray(frame.rgb[..., ::-1]))
                if right is not None:
                    writers["input_right.mp4"].write(np.ascontiguousarray(right[..., ::-1]))
                writers["ar.mp4"].write(np.ascontiguousarray(image[..., ::-1]))
                line = o.to_json()
                line.update({"capture_time": frame.capture_time, "capture_index": frame.index,
                             "latency_ms": {**line["latency_ms"], "capture_to_overlay": latency},
                             "dropped_before": max(0, skipped)})
                fh.write(dumps_clean(line) + "\n")
                if on_frame is not None:
                    on_frame(o, frame.capture_time)
                if display:
                    cv2.imshow("radioguide", image[..., ::-1])
                    if cv2.waitKey(1) & 0xFF in (27, ord("q")):
                        stats.end_reason = "closed by the user"
                        break
            else:
                stats.end_reason = f"{max_frames} frames processed"
        except KeyboardInterrupt:
            stats.end_reason = "interrupted (Ctrl-C)"
        finally:
            camera.stop()
        stats.written = [out / n for n in names]
    if display:
        cv2.destroyAllWindows()
    return stats
