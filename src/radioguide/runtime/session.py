"""The session loop: frames from a source through the pipeline into the sinks.

One loop for every kind of session: a recording (:class:`~radioguide.runtime.sources.
RecordingFrames`), a live camera (:class:`radioguide.live.LiveFrames`) or the phantom's replay.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field

from radioguide.gamma.gamma_map import HotSpot
from radioguide.runtime.frame import StopSession
from radioguide.runtime.pipeline import ArPipeline
from radioguide.runtime.stages import Controls, CountSource, FrameSource, OutputSink

__all__ = ["SessionStats", "run_session"]


@dataclass
class SessionStats:
    """What a session did.

    Attributes:
        processed: Frames run through the pipeline.
        detected: Frames with the probe detected.
        end_reason: Why the session ended (the source's reason when it ran out).
        interrupted: Ended by Ctrl-C.
        process_s: Seconds spent in the pipeline, all frames together.
        hot_spots: The final hot spots (:meth:`ArPipeline.finish`).
    """

    processed: int = 0
    detected: int = 0
    end_reason: str = ""
    interrupted: bool = False
    process_s: float = 0.0
    hot_spots: list[HotSpot] = field(default_factory=list)


def run_session(frames: FrameSource, pipeline: ArPipeline, sinks: Sequence[OutputSink] = (),
                counts: CountSource | None = None, max_frames: int | None = None,
                duration_s: float | None = None,
                progress: Callable[[int], None] | None = None,
                controls: Controls | None = None) -> SessionStats:
    """Run a session until the source ends, ``max_frames`` are done, time is up, or Ctrl-C.

    Each frame: the requests of ``controls`` (a background reading, clearing the map), its
    reading from ``counts``, :meth:`ArPipeline.process`, the source's
    :meth:`~radioguide.runtime.stages.FrameSource.annotate`, then every sink in order. A
    :class:`~radioguide.runtime.frame.StopSession` from the source or a sink ends the session
    with its message as the reason; Ctrl-C ends it as interrupted. Either way the sinks close
    normally (their files are kept) and the pipeline is finished. Any other error leaves the
    sinks' files out and propagates.

    Args:
        frames: The frame source.
        pipeline: The pipeline.
        sinks: The outputs, entered before the first frame and left after the last.
        counts: The probe's readings (None: no counts).
        max_frames: Stop after this many frames.
        duration_s: Stop once this many seconds have passed (checked before each frame).
        progress: Called with the number of frames done after each.
        controls: Requests applied between frames (e.g.
            :class:`~radioguide.runtime.controls.SessionControls`).

    Returns:
        The session's statistics.
    """
    stats = SessionStats()
    start = time.perf_counter()
    stream = iter(frames)
    try:
        with ExitStack() as stack:
            for sink in sinks:
                stack.enter_context(sink)
            try:
                while True:
                    if max_frames is not None and stats.processed >= max_frames:
                        stats.end_reason = f"{max_frames} frames processed"
                        break
                    if duration_s is not None and time.perf_counter() - start > duration_s:
                        stats.end_reason = f"duration of {duration_s:g} s reached"
                        break
                    frame = next(stream, None)
                    if frame is None:
                        stats.end_reason = frames.end_reason
                        break
                    if controls is not None:
                        controls.apply(pipeline, frame.index, frame.time_s)
                    c, d = counts.reading(frame) if counts is not None else (0, 0.0)
                    t0 = time.perf_counter()
                    output = pipeline.process(frame.left, frame.right, frame.time_s, c, d)
                    stats.process_s += time.perf_counter() - t0
                    frames.annotate(frame, output)
                    stats.processed += 1
                    stats.detected += output.track.detected
                    for sink in sinks:
                        sink.write(frame, output)
                    if progress is not None:
                        progress(stats.processed)
            except StopSession as stop:
                stats.end_reason = str(stop)
            except KeyboardInterrupt:
                stats.end_reason, stats.interrupted = "interrupted (Ctrl-C)", True
    finally:
        close = getattr(stream, "close", None)
        if close is not None:
            close()  # a generator source releases its camera or files
    stats.hot_spots = pipeline.finish()
    return stats
