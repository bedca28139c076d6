"""Video output: RGB frames to an mp4 (mp4v) or a lossless avi (HuffYUV), renamed on close.

The codec follows the suffix: ``.mp4`` is lossy and small (the AR view, previews), ``.avi`` is
HuffYUV, lossless (a live session's raw input, which a replay must see pixel for pixel; about
20 ms a 1280 x 720 frame on one core and 0.4-1.2 MB a frame). With ``background=True`` the
frames are encoded in a thread (OpenCV releases the GIL), so a live loop does not wait on it.
"""

from __future__ import annotations

import os
import queue
import threading
from contextlib import ExitStack
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.utils.atomic import atomic_path

__all__ = ["Mp4Writer", "is_lossless_video"]

_CODECS = {".mp4": "mp4v", ".avi": "HFYU"}


def is_lossless_video(path: str | os.PathLike[str]) -> bool:
    """Whether :class:`Mp4Writer` writes ``path`` losslessly (an ``.avi``)."""
    return Path(path).suffix.lower() == ".avi"


class Mp4Writer:
    """A video writer for ``with`` blocks: the file appears under its name only when it closes.

    An exception inside the block leaves no file (nor a temporary one) behind.

    Args:
        path: The ``.mp4`` (mp4v) or ``.avi`` (HuffYUV, lossless) to write.
        fps: Frame rate.
        size: (width, height) of every frame, px.
        background: Encode in a thread; :meth:`write` then copies the frame and returns (at
            most ``queue_frames`` wait; more wait for room).
        queue_frames: Frames the thread may have waiting.

    Raises:
        DataError: If the suffix is neither, or OpenCV cannot open a writer there.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float, size: tuple[int, int],
                 background: bool = False, queue_frames: int = 32) -> None:
        self.path, self.fps, self.size = path, fps, size
        codec = _CODECS.get(Path(path).suffix.lower())
        if codec is None:
            raise DataError(f"{path}: a video is written as .mp4 or .avi (lossless)")
        self.codec = codec
        self.background = background
        self._stack = ExitStack()
        self._writer: cv2.VideoWriter | None = None
        self._queue: queue.Queue[NDArray[np.uint8] | None] = queue.Queue(queue_frames)
        self._thread: threading.Thread | None = None
        self.frames = 0

    def __enter__(self) -> Mp4Writer:
        tmp = self._stack.enter_context(atomic_path(self.path))
        # the temporary name keeps the suffix's container
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*self.codec), self.fps,
                                 self.size)
        self._stack.callback(writer.release)
        if not writer.isOpened():
            self._stack.close()
            raise DataError(f"cannot open a video writer for {self.path} ({self.codec})")
        self._writer = writer
        if self.background:
            self._thread = threading.Thread(target=self._encode, name="video-writer",
                                            daemon=True)
            self._thread.start()
            self._stack.callback(self._drain)
        return self

    def _encode(self) -> None:
        writer = self._writer
        assert writer is not None
        while (bgr := self._queue.get()) is not None:
            writer.write(bgr)

    def _drain(self) -> None:
        """Let the thread write what waits, then end it (before the writer is released)."""
        self._queue.put(None)
        assert self._thread is not None
        self._thread.join()

    def write(self, rgb: NDArray[np.uint8]) -> None:
        """Append one (H, W, 3) uint8 RGB frame."""
        assert self._writer is not None, "Mp4Writer.write outside its with block"
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)  # a copy: the caller may reuse ``rgb``
        if self._thread is not None:
            self._queue.put(bgr)
        else:
            self._writer.write(bgr)
        self.frames += 1

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._stack.__exit__(exc_type, exc, tb)
        self._writer = None
