"""Read frames from a video file or an image folder, with their time stamps."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError

__all__ = ["IMAGE_SUFFIXES", "FrameSource", "read_rgb"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def read_rgb(path: str | os.PathLike[str]) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB of an image file.

    Raises:
        DataError: If the file is missing or not an image OpenCV reads.
    """
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DataError(f"cannot read image {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


class FrameSource:
    """RGB frames of a video (anything OpenCV's FFmpeg reads) or of a folder of images.

    Args:
        path: A video file or a folder of images (sorted by name).
        fps: Frame rate for image folders (videos use their own).

    Attributes:
        count: Frames in the folder, or those a video's header announces (0: unknown).
        count_is_exact: Whether ``count`` was counted (a folder), not announced (a video).
        decoded: Frames read by the last complete or partial iteration.

    Raises:
        DataError: If the path is missing, unreadable, or holds no frames.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float = 25.0) -> None:
        self.path = Path(path)
        self._files: list[Path] | None = None
        self.decoded = 0
        if self.path.is_dir():
            self._files = sorted(p for p in self.path.iterdir()
                                 if p.suffix.lower() in IMAGE_SUFFIXES)
            if not self._files:
                raise DataError(f"{self.path}: no images in the folder")
            self.fps = float(fps)
            first = cv2.imread(str(self._files[0]), cv2.IMREAD_COLOR)
            if first is None:
                raise DataError(f"{self._files[0]}: unreadable image")
            self.size = (first.shape[1], first.shape[0])
            self.count = len(self._files)
            self.count_is_exact = True
        elif self.path.is_file():
            cap = cv2.VideoCapture(str(self.path))
            ok, first = cap.read() if cap.isOpened() else (False, None)
            if not ok or first is None:
                cap.release()
                raise DataError(f"{self.path}: unreadable video")
            fps_v = cap.get(cv2.CAP_PROP_FPS)
            self.fps = float(fps_v) if fps_v and fps_v > 0 else float(fps)
            self.size = (first.shape[1], first.shape[0])
            self.count = max(0, int(cap.get(cv2.CAP_PROP_FRAME_COUNT)))
            self.count_is_exact = False
            cap.release()
        else:
            raise DataError(f"{self.path}: no such video or folder")

    def __iter__(self) -> Iterator[tuple[int, float, NDArray[np.uint8]]]:
        """Yield ``(index, time_s, rgb)``; a frame of another size raises DataError."""
        self.decoded = 0
        if self._files is not None:
            for i, f in enumerate(self._files):
                img = cv2.imread(str(f), cv2.IMREAD_COLOR)
                if img is None:
                    raise DataError(f"{f}: unreadable image")
                self.decoded = i + 1
                yield i, i / self.fps, self._check(img, f"{f}")
            return
        cap = cv2.VideoCapture(str(self.path))
        try:
            i = 0
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                self.decoded = i + 1
                yield i, i / self.fps, self._check(img, f"{self.path} frame {i}")
                i += 1
        finally:
            cap.release()

    def _check(self, bgr: NDArray[np.uint8], where: str) -> NDArray[np.uint8]:
        if (bgr.shape[1], bgr.shape[0]) != self.size:
            raise DataError(f"{where}: frame size {bgr.shape[1]}x{bgr.shape[0]} differs from "
                            f"{self.size[0]}x{self.size[1]}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)  # a contiguous copy, ~10x numpy's
