"""Frame and count sources of recorded sessions: videos or image folders, counts files."""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.gamma.readings import CountReading
from radioguide.runtime.frame import Frame, FrameOutput

__all__ = ["FrameCountsSource", "RecordingFrames", "TimedReadings"]

# What a recording's video or folder gives per frame: (index, time in s, RGB image).
RecordedFrame = tuple[int, float, NDArray[np.uint8]]


class RecordingFrames:
    """The frames of a recording: a left (or only) stream and an optional right one.

    Args:
        left: The left frames, e.g. a :class:`radioguide.utils.frames.FrameSource`.
        fps: Their frame rate, frames/s.
        size: (width, height) of a frame, px.
        right: The right frames, of the same length.
        names: What to call the left and right streams in errors (their paths).

    Frames are stamped with the wall-clock time as if the recording started when the
    iteration did (``wall_time_s``; for streaming, e.g. OpenIGTLink).

    Raises:
        DataError: While iterating, when one stream ends before the other.
    """

    def __init__(self, left: Iterable[RecordedFrame], fps: float, size: tuple[int, int],
                 right: Iterable[RecordedFrame] | None = None,
                 names: tuple[str, str] = ("left", "right")) -> None:
        self.left, self.right = left, right
        self.fps, self.size = fps, size
        self.names = names
        self.end_reason = "the recording ended"

    def __iter__(self) -> Iterator[Frame]:
        right = iter(self.right) if self.right is not None else None
        done = 0
        start_wall = time.time()
        for index, time_s, rgb in self.left:
            rgb_right = None
            if right is not None:
                nxt = next(right, None)
                if nxt is None:
                    raise DataError(f"{self.names[1]}: ends at frame {index}, before "
                                    f"{self.names[0]}")
                rgb_right = nxt[2]
            yield Frame(index, time_s, rgb, rgb_right, start_wall + time_s)
            done = index + 1
        if right is not None and next(right, None) is not None:
            raise DataError(f"{self.names[0]}: ends at frame {done}, before {self.names[1]}")

    def annotate(self, frame: Frame, output: FrameOutput) -> None:
        """Nothing to add to a recorded frame."""


class FrameCountsSource:
    """Counts already summed per frame (e.g. by :func:`radioguide.gamma.align_to_frames`).

    Args:
        counts: (F,) counts read during each frame.
        dwell_s: (F,) their dwell, s (0: no reading).
    """

    def __init__(self, counts: NDArray[np.integer], dwell_s: NDArray[np.floating]) -> None:
        self.counts = np.asarray(counts)
        self.dwell_s = np.asarray(dwell_s)

    def reading(self, frame: Frame) -> tuple[int, float]:
        """The frame's sums; (0, 0.0) past the arrays' end."""
        if frame.index >= len(self.counts):
            return 0, 0.0
        return int(self.counts[frame.index]), float(self.dwell_s[frame.index])


class TimedReadings:
    """Recorded readings handed to frames by time (a counts file beside a live camera).

    Each frame gets the readings not yet handed on whose time, less ``offset_s``, is at most
    the frame's ``time_s`` (both on the session's clock).

    Args:
        readings: Readings in time order.
        offset_s: Probe-to-video offset, s (positive: the readings are stamped late).
    """

    def __init__(self, readings: list[CountReading], offset_s: float = 0.0) -> None:
        self.readings, self.offset_s = readings, offset_s
        self._next = 0

    def reading(self, frame: Frame) -> tuple[int, float]:
        """The sums of the readings due by this frame."""
        start = self._next
        while (self._next < len(self.readings)
               and self.readings[self._next].time_s - self.offset_s <= frame.time_s):
            self._next += 1
        due = self.readings[start:self._next]
        return sum(r.counts for r in due), float(sum(r.dwell_s for r in due))
