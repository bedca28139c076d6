"""The AR pipeline on a live camera: newest frame first, latency measured, drops shown.

:class:`LiveFrames` is the session's frame source: each frame is the newest captured (what
arrived while the previous one was processed is dropped, counted, and shown in the overlay);
once processed, the AR view is stamped with the capture-to-overlay latency (from the capture
time stamp to the finished overlay) and the drop count. :func:`run_live` runs it through
:func:`radioguide.runtime.run_session`, writing the raw input (lossless, so the session can be
replayed: :mod:`radioguide.runtime.replay`) and the AR view to disk, each encoded in a thread.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.gamma_map import HotSpot
from radioguide.live.capture import StereoCamera
from radioguide.runtime import (
    ArPipeline,
    CallbackSink,
    Controls,
    CountSource,
    Frame,
    FrameOutput,
    JsonLinesSink,
    OutputSink,
    StopSession,
    VideoSink,
    WhileRecording,
    run_session,
)

__all__ = ["DisplaySink", "LiveFrames", "LiveStats", "display_available", "run_live"]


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
        hot_spots: The final hot spots.
    """

    processed: int = 0
    dropped: int = 0
    latency_ms: list[float] = field(default_factory=list)
    detected: int = 0
    end_reason: str = ""
    written: list[Path] = field(default_factory=list)
    hot_spots: list[HotSpot] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """Plain values for ``summary.json``."""
        lat = np.asarray(self.latency_ms) if self.latency_ms else np.full(1, np.nan)
        total = self.processed + self.dropped
        return {"frames_processed": self.processed, "frames_dropped": self.dropped,
                "drop_rate": self.dropped / total if total else 0.0,
                "latency_ms": {"median": float(np.median(lat)),
                               "p95": float(np.percentile(lat, 95)), "max": float(np.max(lat))},
                "detected": self.detected, "end_reason": self.end_reason,
                "hot_spots": [h.to_json() for h in self.hot_spots]}


def display_available() -> bool:
    """Whether OpenCV can open a window here (a GUI build and a display)."""
    import os

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    return "GUI: NONE" not in cv2.getBuildInformation().replace("  ", " ")


def _stamp(image: NDArray[np.uint8], latency_ms: float, dropped: int,
           count_status: str | None = None) -> None:
    lines = [(f"LIVE  {latency_ms:5.0f} ms  dropped {dropped}",
              (255, 255, 255) if dropped == 0 else (255, 190, 0))]
    if count_status is not None:  # a silent or lost count source: not zero counts
        lines.append((count_status.upper(), (255, 80, 60)))
    h = image.shape[0]
    for k, (text, colour) in enumerate(lines):
        y = h - 12 - 22 * k
        cv2.putText(image, text, (10, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3,
                    cv2.LINE_AA)
        cv2.putText(image, text, (10, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1,
                    cv2.LINE_AA)


class LiveFrames:
    """A live camera as a session's frame source (newest frame first).

    Each :class:`~radioguide.runtime.Frame` has ``time_s`` from the session's start,
    ``wall_time_s`` the capture time, and the extra JSON fields ``capture_time``,
    ``capture_index`` and ``dropped_before``; :meth:`annotate` adds the capture-to-overlay
    latency (``latency_ms.capture_to_overlay``) and stamps it on the AR view.

    Args:
        camera: The started camera (stopped when the iteration ends).
        frame_timeout_s: A camera silent this long has stopped.
        count_status: What to show about the count source (e.g.
            :meth:`radioguide.probe.StreamCounts.status`: "probe silent 4 s"; None: fine).

    Attributes:
        dropped: Captured frames skipped because the pipeline was busy.
        latency_ms: Capture-to-overlay latency of each processed frame.
    """

    def __init__(self, camera: StereoCamera, frame_timeout_s: float = 2.0,
                 count_status: Callable[[], str | None] | None = None) -> None:
        self.camera = camera
        self.count_status = count_status
        self.fps = camera.left.fps
        self.size = camera.size
        self.frame_timeout_s = frame_timeout_s
        self.end_reason = ""
        self.dropped = 0
        self.latency_ms: list[float] = []
        self._last_capture = 0.0  # the last frame's capture time (monotonic clock)

    def __iter__(self) -> Iterator[Frame]:
        start_wall = time.time()
        last = -1
        try:
            for index in itertools.count():
                got = self.camera.newest(last, self.frame_timeout_s)
                if got is None:
                    self.end_reason = self.camera.end_reason or "the camera stopped"
                    return
                captured, right = got
                skipped = max(0, captured.index - last - 1)  # also those before the first
                self.dropped += skipped
                last = captured.index
                self._last_capture = captured.capture_monotonic
                yield Frame(index, captured.capture_time - start_wall, captured.rgb, right,
                            captured.capture_time,
                            {"capture_time": captured.capture_time,
                             "capture_index": captured.index, "dropped_before": skipped},
                            captured.capture_monotonic)
        finally:
            self.camera.stop()

    def annotate(self, frame: Frame, output: FrameOutput) -> None:
        """Stamp the latency and drops on the AR view; add the latency to the JSON line."""
        latency = time.perf_counter() - self._last_capture
        image = output.image if output.image is not None else frame.left.copy()
        status = self.count_status() if self.count_status is not None else None
        _stamp(image, 1000.0 * latency, self.dropped, status)
        if status is not None:
            frame.extra["count_status"] = status
        output.image = image
        output.latency_s["capture_to_overlay"] = latency
        self.latency_ms.append(1000.0 * latency)


class DisplaySink:
    """Shows the AR view in a window; Esc or q ends the session ("closed by the user")."""

    def __enter__(self) -> DisplaySink:
        return self

    def __exit__(self, *exc: object) -> None:
        cv2.destroyAllWindows()

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """Show the frame's view.

        Raises:
            StopSession: When the user closes the view.
        """
        cv2.imshow("radioguide", (output.image if output.image is not None
                                  else frame.left)[..., ::-1])
        if cv2.waitKey(1) & 0xFF in (27, ord("q")):
            raise StopSession("closed by the user")


def run_live(camera: StereoCamera, pipeline: ArPipeline, out: Path,
             max_frames: int | None = None, duration_s: float | None = None,
             on_frame: Callable[[FrameOutput, float], None] | None = None,
             display: bool = False, frame_timeout_s: float = 2.0,
             sinks: Sequence[OutputSink] = (), counts: CountSource | None = None,
             controls: Controls | None = None,
             count_status: Callable[[], str | None] | None = None) -> LiveStats:
    """Run until the camera ends, ``max_frames`` are processed, time is up, or Ctrl-C.

    Args:
        camera: The started camera.
        pipeline: The AR pipeline (``draw`` on); finished when the session ends.
        out: Output folder: ``input_left.avi`` (and ``input_right.avi``; lossless), ``ar.mp4``,
            ``frames.jsonl``; each renamed into place when the session ends, however it ends.
        max_frames: Stop after this many processed frames.
        duration_s: Stop after this many seconds.
        on_frame: Called with each output and its capture time (Unix s).
        display: Show the AR view in a window.
        frame_timeout_s: A camera silent this long has stopped.
        sinks: Further outputs (e.g. a :class:`radioguide.igtl.PipelineStreamer`).
        counts: The probe's readings (e.g. :class:`radioguide.probe.StreamCounts`).
        controls: Requests during the session (e.g. from the web view); while its recording
            is paused, the files above skip the frames.
        count_status: What to stamp on the view about the count source (None: fine).

    Returns:
        The session's statistics.
    """
    frames = LiveFrames(camera, frame_timeout_s, count_status)
    names = ["input_left.avi", "ar.mp4", "frames.jsonl"] + (
        ["input_right.avi"] if camera.stereo else [])
    files: list[OutputSink] = [VideoSink(out / "input_left.avi", frames.fps, frames.size,
                                         "left", background=True)]
    if camera.stereo:
        files.append(VideoSink(out / "input_right.avi", frames.fps, frames.size, "right",
                               background=True))
    files += [VideoSink(out / "ar.mp4", frames.fps, frames.size, background=True),
              JsonLinesSink(out / "frames.jsonl")]
    outputs: list[OutputSink] = ([WhileRecording(f, controls) for f in files]
                                 if controls is not None else files)
    if on_frame is not None:
        outputs.append(CallbackSink(on_frame))
    outputs += list(sinks)
    if display:
        outputs.append(DisplaySink())
    session = run_session(frames, pipeline, outputs, counts, max_frames=max_frames,
                          duration_s=duration_s, controls=controls)
    return LiveStats(session.processed, frames.dropped, frames.latency_ms, session.detected,
                     session.end_reason, [out / n for n in names], session.hot_spots)
