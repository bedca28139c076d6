"""Gamma-probe readings: a timestamped CSV, a line-based serial/TCP text stream, frame alignment.

A reading is ``time_s, counts[, dwell_s]``: the counts integrated over the dwell that ends at
``time_s`` (seconds on the video's clock). CSV files have a header naming the columns; stream
lines are the same fields separated by commas or white space.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError

__all__ = ["MAX_RATE_CPS", "CountReading", "FrameCounts", "align_to_frames", "background_rate",
           "parse_count_line", "read_count_stream", "read_counts_csv"]


MAX_RATE_CPS = 1e7
"""The highest count rate accepted, cps: a gamma probe's counter saturates far below it."""


@dataclass(frozen=True)
class CountReading:
    """Counts integrated over ``dwell_s`` up to ``time_s``."""

    time_s: float
    counts: int
    dwell_s: float


def _reading(fields: list[str], where: str, default_dwell: float) -> CountReading:
    try:
        t = float(fields[0])
        c = float(fields[1])
        dwell = float(fields[2]) if len(fields) > 2 and fields[2].strip() else default_dwell
    except (ValueError, IndexError):
        raise DataError(f"{where}: expected 'time_s, counts[, dwell_s]', got "
                        f"{','.join(fields)!r}") from None
    if not (math.isfinite(t) and math.isfinite(c) and math.isfinite(dwell)):
        raise DataError(f"{where}: non-finite value")
    if c < 0 or c != int(c):
        raise DataError(f"{where}: counts must be a non-negative integer, got {fields[1]!r}")
    if dwell <= 0:
        raise DataError(f"{where}: dwell_s must be positive")
    if c > MAX_RATE_CPS * dwell:
        raise DataError(f"{where}: {fields[1].strip()} counts in {dwell:g} s is beyond what a "
                        f"gamma probe can count ({MAX_RATE_CPS:.0e} cps)")
    return CountReading(t, int(c), dwell)


def parse_count_line(line: str, line_no: int, default_dwell_s: float = 0.1) -> CountReading:
    """One stream line (``time_s, counts[, dwell_s]``, commas or white space).

    Raises:
        DataError: Naming the line number, if the line does not parse.
    """
    fields = [f for f in line.replace(",", " ").split()]
    return _reading(fields, f"line {line_no}", default_dwell_s)


def read_counts_csv(path: str | os.PathLike[str], default_dwell_s: float = 0.1
                    ) -> list[CountReading]:
    """Read a counts CSV with a header containing ``time_s`` and ``counts`` (and ``dwell_s``).

    Raises:
        DataError: If the file is missing or empty, a column is missing, a row does not parse
            or time goes backwards (each naming the line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")  # a spreadsheet's byte-order mark is no header
    except OSError as exc:
        raise DataError(f"{p}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise DataError(f"{p}: not a text (CSV) file") from None
    if "\x00" in text:
        raise DataError(f"{p}: not a text (CSV) file")
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise DataError(f"{p}: empty counts file")
    header = [h.strip().lower() for h in rows[0]]
    if "time_s" not in header or "counts" not in header:
        raise DataError(f"{p}: line 1: the header needs 'time_s' and 'counts' columns")
    cols = [header.index("time_s"), header.index("counts")]
    if "dwell_s" in header:
        cols.append(header.index("dwell_s"))
    out: list[CountReading] = []
    for k, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if max(cols[:2]) >= len(row):
            raise DataError(f"{p}: line {k}: expected {len(header)} columns")
        fields = [row[c] if c < len(row) else "" for c in cols]  # dwell may be left empty
        r = _reading(fields, f"{p}: line {k}", default_dwell_s)
        if out and r.time_s < out[-1].time_s:
            raise DataError(f"{p}: line {k}: time goes backwards ({r.time_s} after "
                            f"{out[-1].time_s})")
        out.append(r)
    return out


def read_count_stream(stream: TextIO | Iterable[str], default_dwell_s: float = 0.1,
                      errors: list[str] | None = None) -> Iterator[CountReading]:
    """Readings from a line-based text stream (a serial port or TCP socket's ``makefile()``).

    A live stream must not stop on one bad line: bad lines and out-of-order times are skipped
    and described in ``errors`` (by line number) when a list is given.
    """
    last = -math.inf
    for k, line in enumerate(stream, start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            r = parse_count_line(line, k, default_dwell_s)
        except DataError as exc:
            if errors is not None:
                errors.append(str(exc))
            continue
        if r.time_s < last:
            if errors is not None:
                errors.append(f"line {k}: time goes backwards")
            continue
        last = r.time_s
        yield r


@dataclass(frozen=True)
class FrameCounts:
    """Readings summed per video frame.

    Attributes:
        counts: (F,) counts per frame.
        dwell_s: (F,) dwell per frame, s (0: no reading in that frame).
        frame_of: (N,) the frame each reading went to, -1 where it fell outside the video.
    """

    counts: NDArray[np.int64]
    dwell_s: NDArray[np.float64]
    frame_of: NDArray[np.int64]

    def used(self, n_frames: int | None = None) -> int:
        """Readings that landed on one of the first ``n_frames`` frames (default: any)."""
        limit = len(self.counts) if n_frames is None else n_frames
        return int(np.count_nonzero((self.frame_of >= 0) & (self.frame_of < limit)))


def align_to_frames(readings: list[CountReading], frame_times_s: NDArray[np.float64]
                    ) -> FrameCounts:
    """Counts and dwell per video frame: each reading goes to the frame nearest its time.

    A reading more than half a frame interval before the first or after the last frame lies
    outside the video and goes nowhere (``frame_of`` -1).

    Args:
        readings: Readings in time order.
        frame_times_s: (F,) frame times, increasing.

    Returns:
        The per-frame sums and where each reading went.
    """
    times = np.asarray(frame_times_s, dtype=np.float64)
    counts = np.zeros(len(times), np.int64)
    dwell = np.zeros(len(times), np.float64)
    frame_of = np.full(len(readings), -1, np.int64)
    if len(times) == 0 or not readings:
        return FrameCounts(counts, dwell, frame_of)
    half = 0.5 * float(np.median(np.diff(times))) if len(times) > 1 else math.inf
    for k, r in enumerate(readings):
        i = int(np.clip(np.searchsorted(times, r.time_s), 0, len(times) - 1))
        if i > 0 and abs(times[i - 1] - r.time_s) < abs(times[i] - r.time_s):
            i -= 1
        if abs(times[i] - r.time_s) <= half:
            counts[i] += r.counts
            dwell[i] += r.dwell_s
            frame_of[k] = i
    return FrameCounts(counts, dwell, frame_of)


def background_rate(readings: list[CountReading], start_s: float, end_s: float) -> float:
    """The count rate of the readings taken between two times: a background reading.

    Gamma-probe practice counts over normal tissue, away from the tracer, before the scan;
    a recording that starts that way gives its background from that stretch. A reading
    belongs to it when its whole dwell lies within ``[start_s, end_s]``.

    Args:
        readings: The session's readings.
        start_s: Start of the stretch, s (the readings' clock).
        end_s: Its end, s.

    Returns:
        Counts over dwell, cps.

    Raises:
        DataError: If the stretch is empty, holds no reading or no count.
    """
    if not end_s > start_s:
        raise DataError(f"background window {start_s:g}-{end_s:g} s is empty")
    inside = [r for r in readings
              if r.time_s - r.dwell_s >= start_s - 1e-9 and r.time_s <= end_s + 1e-9]
    if not inside:
        raise DataError(f"no counts reading lies within the background window "
                        f"{start_s:g}-{end_s:g} s")
    counts = sum(r.counts for r in inside)
    if counts == 0:
        raise DataError(f"no counts within the background window {start_s:g}-{end_s:g} s: a "
                        f"background needs a longer window")
    return counts / sum(r.dwell_s for r in inside)
