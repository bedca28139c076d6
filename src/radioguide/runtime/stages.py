"""The stages a session is composed of, as protocols: what each must do, nothing of how.

- :class:`FrameSource`: gives :class:`~radioguide.runtime.frame.Frame` s (a recording, a live
  camera, a replay).
- :class:`Tracker`: the probe's pose in a frame.
- :class:`SurfaceSource`: the tissue surface of a frame (stereo matching, a network).
- :class:`CountSource`: the gamma counts read during a frame.
- :class:`ToolSegmenter`: the instruments in a frame (the gamma map is not drawn over them).
- :class:`OutputSink`: takes every processed frame (a video, JSON lines, OpenIGTLink, a window).
- :class:`Controls`: requests applied between frames (a background reading, clearing the map).

:class:`~radioguide.runtime.pipeline.ArPipeline` takes a tracker, a surface source and a
segmenter; :func:`~radioguide.runtime.session.run_session` takes a frame source, a count source
and sinks.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from radioguide.runtime.frame import Frame, FrameOutput
from radioguide.surface.depth_map import SurfaceEstimate
from radioguide.tracking import TrackResult

__all__ = ["Controls", "CountSource", "FrameSource", "OutputSink", "SurfaceSource",
           "ToolSegmenter", "Tracker"]


@runtime_checkable
class FrameSource(Protocol):
    """Frames of a session, in order; the iteration ends with the session."""

    fps: float
    size: tuple[int, int]
    end_reason: str

    def __iter__(self) -> Iterator[Frame]:
        """The frames (a source may raise ``StopSession`` or ``KeyboardInterrupt``)."""
        ...

    def annotate(self, frame: Frame, output: FrameOutput) -> None:
        """Called once a frame is processed, before the sinks see it (e.g. to stamp latency)."""
        ...


@runtime_checkable
class Tracker(Protocol):
    """Anything that finds the probe's pose in a frame; it never raises on a lost probe."""

    def process(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None = None,
                time_s: float | None = None) -> TrackResult:
        """The probe in this frame (``detected`` False and a NaN pose when it is not seen).

        ``time_s`` is the frame's time, s: a tracker may use it to carry its motion model
        across frames a live session dropped.
        """
        ...


@runtime_checkable
class SurfaceSource(Protocol):
    """Anything that estimates the tissue surface on the left camera's grid.

    Attributes:
        name: What the surface is from (``stereo``, ``learned``), for summaries.
        needs_right: Whether an estimate needs the right image (a mono network does not).
        matches_rows: Whether an update can be confined to image rows (stereo matching).
    """

    name: str
    needs_right: bool
    matches_rows: bool

    def estimate(self, left: NDArray[np.uint8], right: NDArray[np.uint8] | None,
                 current: SurfaceEstimate | None, rows: tuple[int, int] | None
                 ) -> SurfaceEstimate:
        """This frame's surface.

        Args:
            left: (H, W, 3) uint8 RGB.
            right: The right image, or None.
            current: The surface the session holds now (None on the first estimate).
            rows: Estimate only these rows ``[top, bottom)`` (None: the whole image).
        """
        ...


@runtime_checkable
class CountSource(Protocol):
    """The gamma probe's readings, per frame."""

    def reading(self, frame: Frame) -> tuple[int, float]:
        """(counts, dwell in s) read during this frame; (0, 0.0) when nothing was read."""
        ...


@runtime_checkable
class ToolSegmenter(Protocol):
    """Anything that masks the instruments in a frame."""

    def predict_mask(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """(H, W) True on instruments."""
        ...


@runtime_checkable
class OutputSink(Protocol):
    """Takes every processed frame.

    Sinks are context managers: entered before the first frame, left after the last (a file
    sink renames its file into place there, or leaves nothing when the session fails).
    """

    def __enter__(self) -> OutputSink:
        """Open the output."""
        ...

    def __exit__(self, *exc: object) -> None:
        """Close the output."""
        ...

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """One frame and what the pipeline made of it (may raise ``StopSession``)."""
        ...


@runtime_checkable
class Controls(Protocol):
    """Requests to a running session, applied between frames.

    Attributes:
        recording: Whether the session's files take the current frame.
    """

    recording: bool

    def apply(self, pipeline: Any, frame: int, time_s: float) -> list[dict[str, Any]]:
        """Apply what is due before frame ``frame`` (at ``time_s``); returns the events.

        ``pipeline`` is the session's :class:`~radioguide.runtime.pipeline.ArPipeline`.
        """
        ...
