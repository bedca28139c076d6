"""A probe's readings, read in a thread: time-stamped on arrival, never blocking the frames.

:class:`CountStream` opens its transport at :meth:`~CountStream.start` (a transport that
cannot open is an error there, so a command fails at start-up), then reads lines in a thread:
each line that parses becomes a :class:`ProbeReading` stamped with the host's monotonic clock
on arrival; a malformed line is counted and skipped, and logged at most once a second. A link
that drops is reopened every ``reconnect_s`` until it comes back, and each drop and return is
kept in :attr:`~CountStream.events` (and logged), so the session can show and record it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

from radioguide.errors import DataError
from radioguide.probe.formats import LineFormat
from radioguide.probe.transports import LineTransport

__all__ = ["CountStream", "ProbeReading", "StreamEvent"]

LOG = logging.getLogger("radioguide.probe")
MAX_GAP_S = 5.0
"""A reading without a dwell counts from the previous one, if it came at most this long ago."""


@dataclass(frozen=True)
class ProbeReading:
    """One reading as it arrived.

    Attributes:
        counts: Counts.
        dwell_s: Counting interval, s (the line's, else the time since the previous reading,
            else the stream's default).
        source_time_s: The unit's own time stamp, s (None: the line had none).
        host_time_s: Arrival on the host's monotonic clock (``time.perf_counter``, as the
            capture stamps of :mod:`radioguide.live`), s.
    """

    counts: int
    dwell_s: float
    source_time_s: float | None
    host_time_s: float


@dataclass(frozen=True)
class StreamEvent:
    """A change of the link: ``host_time_s`` (monotonic) and what happened."""

    host_time_s: float
    message: str


class CountStream:
    """Reads a transport's lines in a thread (see the module's docstring).

    Args:
        transport: Where the lines come from.
        line_format: How to read a line.
        default_dwell_s: Dwell of a reading whose line has none and has no recent predecessor.
        reconnect_s: Wait between attempts to reopen a dropped link, s.
        clock: The host clock, s (monotonic; that of the frames' capture stamps).
    """

    def __init__(self, transport: LineTransport, line_format: LineFormat | None = None,
                 default_dwell_s: float = 0.1, reconnect_s: float = 1.0,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.transport = transport
        self.line_format = line_format or LineFormat()
        self.default_dwell_s = default_dwell_s
        self.reconnect_s = reconnect_s
        self.clock = clock
        self.malformed = 0
        self.received = 0
        self.events: list[StreamEvent] = []
        self.connected = False
        self._new: list[ProbeReading] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_time: float | None = None  # of the previous reading (source or host)
        self._last_log = -1e9

    @property
    def name(self) -> str:
        """The transport's URI."""
        return self.transport.name

    def start(self) -> CountStream:
        """Open the transport and start reading.

        Raises:
            DataError: If it cannot be opened (one line, naming it).
        """
        try:
            self.transport.open()
        except OSError as exc:
            raise DataError(f"{self.name}: cannot open the count source: "
                            f"{exc.strerror or exc}") from None
        self.connected = True
        self._thread = threading.Thread(target=self._run, name="count-stream", daemon=True)
        self._thread.start()
        return self

    def take(self) -> list[ProbeReading]:
        """The readings that arrived since the last call, in arrival order."""
        with self._lock:
            new, self._new = self._new, []
        return new

    def close(self) -> None:
        """Stop reading (the thread ends within a poll)."""
        self._stop.set()
        self.transport.close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def __enter__(self) -> CountStream:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _event(self, message: str) -> None:
        self.events.append(StreamEvent(self.clock(), message))
        LOG.warning("%s: %s", self.name, message)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                for line in self.transport.lines():
                    self._line(line)
                    if self._stop.is_set():
                        return
                reason = "the link closed"
            except OSError as exc:
                reason = f"the link dropped ({exc.strerror or exc})"
            if self._stop.is_set():
                return
            self.connected = False
            self._event(f"{reason}; reconnecting every {self.reconnect_s:g} s")
            while not self._stop.wait(self.reconnect_s):
                try:
                    self.transport.open()
                except OSError:
                    continue
                self.connected = True
                self._event("reconnected")
                break

    def _line(self, line: str) -> None:
        if not line.strip() or line.lstrip().startswith("#"):
            return
        arrived = self.clock()
        try:
            parsed = self.line_format.parse(line)
        except DataError as exc:
            if self.received == 0 and self.malformed == 0 and not any(
                    ch.isdigit() for ch in line):
                return  # a header line (e.g. "time_s,counts,dwell_s")
            self.malformed += 1
            if arrived - self._last_log >= 1.0:
                self._last_log = arrived
                LOG.warning("%s: skipped a malformed line (%d so far): %s", self.name,
                            self.malformed, exc)
            return
        stamp = parsed.time_s if parsed.time_s is not None else arrived
        dwell = parsed.dwell_s
        if dwell is None:
            gap = stamp - self._last_time if self._last_time is not None else None
            dwell = gap if gap is not None and 0 < gap <= MAX_GAP_S else self.default_dwell_s
        self._last_time = stamp
        reading = ProbeReading(parsed.counts, dwell, parsed.time_s, arrived)
        with self._lock:
            self._new.append(reading)
            self.received += 1
