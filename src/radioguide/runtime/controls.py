"""Commands to a running session: take a background reading, clear the map, pause recording.

A person (the web view's buttons, a key) or a program asks from any thread
(:meth:`SessionControls.request`); the session applies the requests between two frames
(:meth:`SessionControls.apply`, called by :func:`radioguide.runtime.run_session`) and records
each with the frame it took effect on and its result (the background it measured), so a replay
applies the same at the same frames (:class:`RecordedControls`).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable
from typing import Any

from radioguide.errors import DataError
from radioguide.runtime.pipeline import ArPipeline

__all__ = ["ACTIONS", "RecordedControls", "SessionControls"]

ACTIONS = ("background", "clear_map", "pause_recording", "resume_recording")
"""What can be asked: ``background`` (take a background reading over the last
``background_window_s``), ``clear_map`` (forget the readings so far), ``pause_recording`` and
``resume_recording`` (the session's files skip the frames in between)."""


class SessionControls:
    """Requests from other threads, applied between frames and recorded.

    Attributes:
        events: Every request applied: ``{"frame", "time_s", "action", ...}`` (a background
            reading adds ``background_cps``, None when no reading was in its window).
        recording: Whether the session's files take the current frame.
    """

    def __init__(self) -> None:
        self._queue: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self.events: list[dict[str, Any]] = []
        self.recording = True

    def request(self, action: str) -> None:
        """Ask for ``action`` (one of :data:`ACTIONS`) at the next frame.

        Raises:
            DataError: On an unknown action.
        """
        if action not in ACTIONS:
            raise DataError(f"unknown session action {action!r}: one of {', '.join(ACTIONS)}")
        self._queue.put(action)

    def apply(self, pipeline: ArPipeline, frame: int, time_s: float) -> list[dict[str, Any]]:
        """Apply what was asked since the last frame, before frame ``frame`` is processed.

        Returns:
            The events applied now.
        """
        applied = []
        while True:
            try:
                action = self._queue.get_nowait()
            except queue.Empty:
                break
            event: dict[str, Any] = {"frame": frame, "time_s": time_s, "action": action}
            if action == "background":
                event["background_cps"] = pipeline.take_background()
            else:
                _apply(pipeline, action, None)
                if action in ("pause_recording", "resume_recording"):
                    self.recording = action == "resume_recording"
            applied.append(event)
        with self._lock:
            self.events += applied
        return applied


def _apply(pipeline: ArPipeline, action: str, background_cps: float | None) -> None:
    if action == "background" and background_cps is not None:
        pipeline.set_background(background_cps)
    elif action == "clear_map":
        pipeline.clear_map()


class RecordedControls:
    """The events a session recorded, applied again at their frames (for a replay).

    A background reading sets the background the session measured, not a new one.

    Args:
        events: The session's :attr:`SessionControls.events`.
    """

    def __init__(self, events: Iterable[dict[str, Any]]) -> None:
        self.events = [dict(e) for e in events]
        self.recording = True
        for e in self.events:
            if e.get("action") not in ACTIONS or not isinstance(e.get("frame"), int):
                raise DataError(f"not a session event: {e}")

    def apply(self, pipeline: ArPipeline, frame: int, time_s: float) -> list[dict[str, Any]]:
        """Apply the events recorded for frame ``frame``."""
        due = [e for e in self.events if e["frame"] == frame]
        for e in due:
            _apply(pipeline, e["action"], e.get("background_cps"))
        return due
