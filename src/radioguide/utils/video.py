"""MP4 output: RGB frames to an mp4v file, written under a temporary name and renamed on close."""

from __future__ import annotations

import os
from contextlib import ExitStack
from types import TracebackType

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.utils.atomic import atomic_path

__all__ = ["Mp4Writer"]


class Mp4Writer:
    """A video writer for ``with`` blocks: the file appears under its name only when it closes.

    An exception inside the block leaves no file (nor a temporary one) behind.

    Args:
        path: The ``.mp4`` to write.
        fps: Frame rate.
        size: (width, height) of every frame, px.

    Raises:
        DataError: If OpenCV cannot open an mp4v writer there.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float, size: tuple[int, int]) -> None:
        self.path, self.fps, self.size = path, fps, size
        self._stack = ExitStack()
        self._writer: cv2.VideoWriter | None = None
        self.frames = 0

    def __enter__(self) -> Mp4Writer:
        tmp = self._stack.enter_context(atomic_path(self.path))
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, self.size)
        self._stack.callback(writer.release)
        if not writer.isOpened():
            self._stack.close()
            raise DataError(f"cannot open a video writer for {self.path} (mp4v)")
        self._writer = writer
        return self

    def write(self, rgb: NDArray[np.uint8]) -> None:
        """Append one (H, W, 3) uint8 RGB frame."""
        assert self._writer is not None, "Mp4Writer.write outside its with block"
        self._writer.write(np.ascontiguousarray(rgb[..., ::-1]))
        self.frames += 1

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._writer = None
        self._stack.__exit__(exc_type, exc, tb)
