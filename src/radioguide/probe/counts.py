"""A live count stream as a session's count source, every reading recorded.

:class:`StreamCounts` gives each frame the readings that arrived since the previous frame,
up to the frame's capture, once shifted by the offset between the probe and the video
(``offset_s``: a reading that arrives at host time ``h`` counted at ``h - offset_s``). Every
reading is written to a CSV as it is handed on (``counts.csv``: host and source time, the
offset applied, the frame it went to), renamed into place when the session ends.
"""

from __future__ import annotations

import os
import time
from contextlib import ExitStack
from typing import TextIO

from radioguide.probe.stream import CountStream, ProbeReading
from radioguide.runtime.frame import Frame
from radioguide.utils.atomic import atomic_text_file

__all__ = ["RECORD_COLUMNS", "StreamCounts"]

RECORD_COLUMNS = ("time_s", "counts", "dwell_s", "host_time_s", "source_time_s", "offset_s",
                  "frame")
"""Columns of the recorded ``counts.csv``: ``time_s`` is the reading's time on the session's
clock (s from its first frame, offset applied), the others as :class:`ProbeReading`'s;
``frame`` is empty for a reading that arrived after the last frame (or before the first)."""


class StreamCounts:
    """Hands a session's frames the readings of a :class:`CountStream`.

    Args:
        stream: The started stream (closed when the session ends).
        offset_s: Probe-to-video offset, s (positive: the readings arrive late).
        record: Where to write every reading (None: not recorded).
        silent_after_s: A source without a reading this long is shown and noted as silent.

    Attributes:
        handed: Readings given to frames.
        silent_s: Seconds since the last reading arrived, at the last frame (None: none yet).
        notes: When the source fell silent or was lost, and when it came back, on the
            session's clock: ``{"time_s", "message"}`` (for ``summary.json``).
    """

    def __init__(self, stream: CountStream, offset_s: float = 0.0,
                 record: str | os.PathLike[str] | None = None,
                 silent_after_s: float = 2.0) -> None:
        self.stream, self.offset_s, self.record = stream, offset_s, record
        self.silent_after_s = silent_after_s
        self.handed = 0
        self.silent_s: float | None = None
        self.notes: list[dict[str, object]] = []
        self._state = "reading"  # the kind of the last status
        self._waited_s = 0.0  # since the first frame
        self._pending: list[ProbeReading] = []  # arrived, not yet due (arrival order)
        self._last_arrival: float | None = None
        self._start: tuple[float, float] | None = None  # (host, session) time of frame 0
        self._stack = ExitStack()
        self._file: TextIO | None = None

    def __enter__(self) -> StreamCounts:
        if self.record is not None:
            self._file = self._stack.enter_context(atomic_text_file(self.record))
            self._file.write(",".join(RECORD_COLUMNS) + "\n")
        return self

    def __exit__(self, *exc: object) -> None:
        self.stream.close()
        # what arrived but no frame came for: recorded too, without a frame
        for r in self._pending + self.stream.take():
            self._write(r, None)
        self._pending = []
        self._file = None
        self._stack.__exit__(*exc)  # type: ignore[arg-type]

    def reading(self, frame: Frame) -> tuple[int, float]:
        """The counts and dwell of the readings that arrived for this frame."""
        host = frame.host_time_s if frame.host_time_s is not None else time.perf_counter()
        if self._start is None:
            self._start = (host, frame.time_s)
        new = self.stream.take()
        if new:
            self._last_arrival = new[-1].host_time_s
            self._pending += new
        if self._last_arrival is not None:
            self.silent_s = max(0.0, host - self._last_arrival)
        self._note(frame.time_s, host)
        n_due = sum(1 for r in self._pending if r.host_time_s - self.offset_s <= host)
        due, self._pending = self._pending[:n_due], self._pending[n_due:]
        for r in due:
            self._write(r, frame.index)
        self.handed += len(due)
        return sum(r.counts for r in due), float(sum(r.dwell_s for r in due))

    def status(self) -> str | None:
        """What the view shows about the source: None while readings come, else why not."""
        return self._status()[1]

    def _status(self) -> tuple[str, str | None]:
        """(kind, text): ``reading``, ``lost``, ``waiting`` or ``silent``, and what to show."""
        if not self.stream.connected:
            return "lost", "count source lost: reconnecting"
        if self.silent_s is None:
            return (("waiting", "no readings yet") if self._waited_s > self.silent_after_s
                    else ("reading", None))
        if self.silent_s > self.silent_after_s:
            return "silent", f"probe silent {self.silent_s:.0f} s"
        return "reading", None

    def _note(self, time_s: float, host: float) -> None:
        """Note on the session's clock when the source's kind of state changes."""
        assert self._start is not None
        self._waited_s = host - self._start[0]
        kind, text = self._status()
        if kind != self._state:
            self.notes.append({"time_s": time_s, "message": text or "readings again"})
            self._state = kind

    def _write(self, r: ProbeReading, frame: int | None) -> None:
        if self._file is None or self._start is None:
            return
        host0, session0 = self._start
        time_s = session0 + (r.host_time_s - self.offset_s - host0)
        source = "" if r.source_time_s is None else repr(r.source_time_s)
        self._file.write(f"{time_s!r},{r.counts},{r.dwell_s!r},{r.host_time_s!r},{source},"
                         f"{self.offset_s!r},{'' if frame is None else frame}\n")
        self._file.flush()
