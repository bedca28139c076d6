"""A live session's record and its replay.

A live session writes, beside its outputs, what is needed to redo it (:func:`write_session_record`):
the raw input (``input_left.avi``, ``input_right.avi``: lossless), ``calibration.yaml``,
``marker/`` (``marker.json`` and its texture), ``counts.csv`` (every reading as it arrived, with
the frame it went to), ``frames.jsonl`` (each processed frame's time and the frame each
background surface update came from) and ``session.json`` (the pipeline's settings, the count
source, the requests made during the session). :func:`load_replay` reads it back; the frames
(:class:`ReplayFrames`), their counts, the surface schedule and the requests
(:class:`~radioguide.runtime.controls.RecordedControls`) then give the same ``frames.jsonl``.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.runtime.frame import Frame, FrameOutput
from radioguide.utils.atomic import write_text_atomic
from radioguide.utils.frames import FrameSource
from radioguide.utils.jsonio import dumps_clean, read_json_lines

__all__ = ["SESSION_FILE", "ReplayFrames", "ReplaySession", "load_replay",
           "write_session_record"]

SESSION_FILE = "session.json"
FORMAT = "radioguide live session"
_CAPTURE_FIELDS = ("capture_time", "capture_index", "dropped_before")


def write_session_record(out: Path, calibration: str | os.PathLike[str],
                         marker_json: str | os.PathLike[str],
                         marker_texture: str | os.PathLike[str],
                         settings: dict[str, Any]) -> list[Path]:
    """Copy the calibration and marker into ``out`` and write ``session.json``.

    Args:
        out: The session's folder.
        calibration: Its calibration YAML (copied as ``calibration.yaml``).
        marker_json: Its ``marker.json`` (copied into ``marker/`` with the texture).
        marker_texture: The marker's texture image.
        settings: ``session.json``'s content (inputs, fps, pipeline, counts, events, models).

    Returns:
        The files written.
    """
    marker_dir = out / "marker"
    marker_dir.mkdir(parents=True, exist_ok=True)
    written = [out / "calibration.yaml", marker_dir / "marker.json",
               marker_dir / Path(marker_texture).name]
    for src, dst in zip((calibration, marker_json, marker_texture), written, strict=True):
        if Path(src).resolve() != dst.resolve():
            shutil.copyfile(src, dst)
    write_text_atomic(out / SESSION_FILE,
                      dumps_clean({"format": FORMAT, "version": 1, **settings}, indent=2) + "\n")
    return written + [out / SESSION_FILE]


@dataclass(frozen=True)
class ReplaySession:
    """A recorded live session, read back.

    Attributes:
        folder: Its folder.
        settings: ``session.json``.
        left: The left input video.
        right: The right input video (None: mono).
        times_s: (F,) each processed frame's time on the session's clock, s.
        capture: Each frame's capture fields of ``frames.jsonl`` (capture time, index, drops).
        surface_schedule: ``{computed_from_frame: installed_at_frame}`` of the surface updates.
        counts: (F,) counts each frame was given (from ``counts.csv``'s ``frame`` column, or
            ``frames.jsonl`` when no stream was recorded).
        dwell_s: (F,) their dwell, s.
    """

    folder: Path
    settings: dict[str, Any]
    left: Path
    right: Path | None
    times_s: NDArray[np.float64]
    capture: list[dict[str, Any]]
    surface_schedule: dict[int, int]
    counts: NDArray[np.int64]
    dwell_s: NDArray[np.float64]

    @property
    def calibration(self) -> Path:
        """The session's calibration YAML."""
        return self.folder / "calibration.yaml"

    @property
    def marker(self) -> Path:
        """The session's ``marker.json``."""
        return self.folder / "marker" / "marker.json"

    @property
    def events(self) -> list[dict[str, Any]]:
        """The requests applied during the session (background readings, map cleared)."""
        return list(self.settings.get("events", []))


def _need(path: Path, what: str) -> Path:
    if not path.is_file():
        raise DataError(f"{path.parent}: not a replayable session: {path.name} ({what}) is "
                        f"missing")
    return path


def _frames_jsonl(path: Path) -> list[dict[str, Any]]:
    lines = read_json_lines(path)
    for k, line in enumerate(lines):
        try:
            float(line["time_s"])
        except (ValueError, KeyError, TypeError):
            raise DataError(f"{path}: frame {k}: no time_s") from None
        if line.get("frame") != k:
            raise DataError(f"{path}: frame {line.get('frame')} where {k} was expected")
    return lines


def _frame_counts(path: Path, n: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    counts, dwell = np.zeros(n, np.int64), np.zeros(n)
    rows = path.read_text(encoding="utf-8").splitlines()
    header = rows[0].split(",") if rows else []
    if not {"counts", "dwell_s", "frame"} <= set(header):
        raise DataError(f"{path}: line 1: a recorded counts.csv has counts, dwell_s and frame")
    c, d, f = (header.index(k) for k in ("counts", "dwell_s", "frame"))
    for k, row in enumerate(rows[1:], start=2):
        cells = row.split(",")
        if len(cells) > f and not cells[f].strip():
            continue  # arrived when no frame came (after the last)
        try:
            frame = int(cells[f])
            if not 0 <= frame < n:
                raise ValueError
            counts[frame] += int(cells[c])
            dwell[frame] += float(cells[d])
        except (ValueError, IndexError):
            raise DataError(f"{path}: line {k}: not a reading of frames 0-{n - 1}") from None
    return counts, dwell


def load_replay(folder: str | os.PathLike[str]) -> ReplaySession:
    """Read a live session's record.

    Raises:
        DataError: If a file is missing (naming it), ``session.json`` is not a session's, the
            recording was paused (frames missing from it), or a file does not parse.
    """
    root = Path(folder)
    if not root.is_dir():
        raise DataError(f"{root}: no such session folder")
    meta_path = _need(root / SESSION_FILE, "the session's settings")
    try:
        settings = json.loads(meta_path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError):
        raise DataError(f"{meta_path}: not JSON") from None
    if not isinstance(settings, dict) or settings.get("format") != FORMAT:
        raise DataError(f"{meta_path}: not a radioguide live session's session.json")
    if settings.get("recording_paused"):
        raise DataError(f"{root}: its recording was paused, so frames are missing from it: "
                        f"a replay cannot redo the session across the gap")
    inputs = settings.get("inputs", {})
    left = _need(root / str(inputs.get("left", "input_left.avi")), "the left video")
    right = (_need(root / str(inputs["right"]), "the right video")
             if inputs.get("right") else None)
    _need(root / "calibration.yaml", "the calibration")
    _need(root / "marker" / "marker.json", "the marker")
    lines = _frames_jsonl(_need(root / "frames.jsonl", "the frames' times"))
    n = len(lines)
    schedule = {int(line["surface_update_from"]): int(line["frame"]) for line in lines
                if line.get("surface_update_from") is not None}
    if (settings.get("counts") or {}).get("recorded"):
        counts, dwell = _frame_counts(_need(root / "counts.csv", "the readings"), n)
    else:  # no stream recorded (none, or a counts file): what each frame was given
        counts = np.array([int(line.get("counts") or 0) for line in lines], np.int64)
        dwell = np.array([float(line.get("dwell_s") or 0.0) for line in lines])
    return ReplaySession(root, settings, left, right,
                         np.array([float(line["time_s"]) for line in lines]),
                         [{k: line[k] for k in _CAPTURE_FIELDS if k in line} for line in lines],
                         schedule, counts, dwell)


class ReplayFrames:
    """The frames of a recorded session, at the times they were processed.

    Each frame has the recorded ``time_s`` and the capture fields of the recorded
    ``frames.jsonl`` line as its extra JSON fields.

    Raises:
        DataError: While iterating, when a video holds fewer frames than ``frames.jsonl``.
    """

    def __init__(self, session: ReplaySession) -> None:
        self.session = session
        self._left = FrameSource(session.left)
        self._right = FrameSource(session.right) if session.right is not None else None
        self.fps, self.size = self._left.fps, self._left.size
        self.end_reason = "the recording ended"

    def __iter__(self) -> Iterator[Frame]:
        s = self.session
        right = iter(self._right) if self._right is not None else None
        n = len(s.times_s)
        left = iter(self._left)
        for index in range(n):
            got = next(left, None)
            got_right = next(right, None) if right is not None else None
            if got is None or (right is not None and got_right is None):
                raise DataError(f"{s.folder}: the input video ends at frame {index} of {n}")
            yield Frame(index, float(s.times_s[index]), got[2],
                        None if got_right is None else got_right[2],
                        float(s.capture[index].get("capture_time", 0.0)), s.capture[index])

    def annotate(self, frame: Frame, output: FrameOutput) -> None:
        """Nothing to add to a replayed frame."""
