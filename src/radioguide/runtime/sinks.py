"""Output sinks of a session: videos, JSON lines, the outputs in memory, a callback."""

from __future__ import annotations

import os
from collections.abc import Callable
from contextlib import ExitStack
from typing import Literal, TextIO

import numpy as np
from numpy.typing import NDArray

from radioguide.runtime.frame import Frame, FrameOutput
from radioguide.runtime.stages import Controls, OutputSink
from radioguide.utils.atomic import atomic_text_file
from radioguide.utils.jsonio import dumps_clean
from radioguide.utils.video import Mp4Writer

__all__ = ["CallbackSink", "JsonLinesSink", "OutputList", "VideoSink", "WhileRecording"]


class VideoSink:
    """A video of the AR view, or of an input stream (renamed into place when the session ends).

    Args:
        path: The ``.mp4`` (lossy) or ``.avi`` (lossless: a replay sees the same pixels).
        fps: Frame rate, frames/s.
        size: (width, height), px.
        view: ``ar`` (the AR view; the input frame where none was drawn), ``left`` or ``right``
            (the input; a frame without a right image adds nothing).
        background: Encode in a thread (a live session does not wait on the encoder).
    """

    def __init__(self, path: str | os.PathLike[str], fps: float, size: tuple[int, int],
                 view: Literal["ar", "left", "right"] = "ar", background: bool = False) -> None:
        self.path, self.view = path, view
        self._writer = Mp4Writer(path, fps, size, background)

    def __enter__(self) -> VideoSink:
        self._writer.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._writer.__exit__(*exc)  # type: ignore[arg-type]

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """Append the frame's view."""
        image: NDArray[np.uint8] | None
        if self.view == "ar":
            image = output.image if output.image is not None else frame.left
        else:
            image = frame.left if self.view == "left" else frame.right
        if image is not None:
            self._writer.write(image)


class JsonLinesSink:
    """``frames.jsonl``: one JSON object a frame.

    Each is :meth:`FrameOutput.to_json` with the source's extra fields; NaN is written as null.

    Args:
        path: The file (renamed into place when the session ends).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = path
        self._stack = ExitStack()
        self._file: TextIO | None = None

    def __enter__(self) -> JsonLinesSink:
        self._file = self._stack.enter_context(atomic_text_file(self.path))
        return self

    def __exit__(self, *exc: object) -> None:
        self._file = None
        self._stack.__exit__(*exc)  # type: ignore[arg-type]

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """Append the frame's line."""
        line = output.to_json()
        line.update(frame.extra)
        assert self._file is not None, "JsonLinesSink.write outside its with block"
        self._file.write(dumps_clean(line) + "\n")


class OutputList:
    """Keeps every output in :attr:`outputs` (for a session run from Python)."""

    def __init__(self) -> None:
        self.outputs: list[FrameOutput] = []

    def __enter__(self) -> OutputList:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """Keep the output."""
        self.outputs.append(output)


class CallbackSink:
    """Calls a function with every output and its frame's wall-clock time (Unix s).

    Args:
        on_frame: ``on_frame(output, wall_time_s)``.
    """

    def __init__(self, on_frame: Callable[[FrameOutput, float], None]) -> None:
        self.on_frame = on_frame

    def __enter__(self) -> CallbackSink:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """Pass the output on."""
        self.on_frame(output, frame.wall_time_s)


class WhileRecording:
    """Passes frames on to ``sink`` only while ``controls.recording`` (a paused recording).

    Args:
        sink: The file output.
        controls: The session's controls.

    Attributes:
        skipped: Frames not passed on.
    """

    def __init__(self, sink: OutputSink, controls: Controls) -> None:
        self.sink, self.controls = sink, controls
        self.skipped = 0

    def __enter__(self) -> WhileRecording:
        self.sink.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.sink.__exit__(*exc)

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """Pass the frame on, or skip it."""
        if self.controls.recording:
            self.sink.write(frame, output)
        else:
            self.skipped += 1
