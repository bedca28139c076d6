"""Live cameras: a capture thread per device, time stamps at capture, newest frame only.

A laparoscope stream must never queue up latency: the capture thread keeps only the newest
frame; a frame the pipeline had no time for is overwritten and counted as dropped. A video
file can stand in for a camera (:class:`CameraSource` with a path): it is paced at its own
frame rate, so the pipeline meets it as it would meet a real device. A stereo laparoscope is
two devices or one side-by-side stream (left half, right half).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError

__all__ = ["CameraSource", "CapturedFrame", "StereoCamera"]


@dataclass(frozen=True)
class CapturedFrame:
    """One captured frame.

    Attributes:
        index: Capture counter of the device (gaps = frames dropped before use).
        capture_time: Wall-clock capture time, seconds since 1970.
        capture_monotonic: ``time.perf_counter()`` at capture, for latency.
        rgb: (H, W, 3) uint8 RGB.
    """

    index: int
    capture_time: float
    capture_monotonic: float
    rgb: NDArray[np.uint8]


class CameraSource:
    """A camera (device index, or URL) or a video file behind the same interface.

    Args:
        device: Device index (``0``), a stream URL, or a video file (a virtual camera).
        fps: Pace of a video file (default: its own frame rate).
        width: Requested capture width (devices only; None = the device's default).
        height: Requested capture height.
        loop: A video file starts again from its first frame when it ends (a camera that
            never stops, for soak tests).
        preload: A video file is decoded into memory before the capture starts, so that, as
            from a capture card, a frame costs the session no decoding (only the colour
            conversion a device's frames need too). At most ``preload_limit_bytes``.
        preload_limit_bytes: The most memory a preloaded video may take.

    Raises:
        DataError: If the camera does not open or gives no first frame, or a preloaded video
            does not fit ``preload_limit_bytes``.
    """

    def __init__(self, device: int | str, fps: float | None = None, width: int | None = None,
                 height: int | None = None, loop: bool = False, preload: bool = False,
                 preload_limit_bytes: int = 4 << 30) -> None:
        self.device = device
        self.is_file = isinstance(device, str) and Path(device).is_file()
        self.loop = loop and self.is_file
        if preload and not self.is_file:
            raise DataError(f"camera {device!r}: only a video file can be preloaded")
        self._cap = cv2.VideoCapture(device)
        if not self._cap.isOpened():
            raise DataError(f"camera {device!r} did not open")
        if not self.is_file:
            if width:
                self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            if height:
                self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        file_fps = self._cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps or (file_fps if file_fps and file_fps > 0 else 25.0))
        ok, first = self._cap.read()
        if not ok or first is None:
            self._cap.release()
            raise DataError(f"camera {device!r} opened but gave no frame")
        self.size = (first.shape[1], first.shape[0])
        self._preloaded: list[NDArray[np.uint8]] | None = (
            self._preload(first, preload_limit_bytes) if preload else None)
        self._latest: CapturedFrame | None = None
        self._first = first
        self._lock = threading.Condition()
        self._stop = threading.Event()
        self.ended = False
        self.end_reason = ""
        self.captured = 0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _preload(self, first: NDArray[np.uint8], limit: int) -> list[NDArray[np.uint8]]:
        """Every frame of the file (BGR), the first included; the file is then closed."""
        frames = [first]
        while True:
            ok, bgr = self._cap.read()
            if not ok or bgr is None:
                break
            frames.append(bgr)
            if len(frames) * first.nbytes > limit:
                self._cap.release()
                raise DataError(f"camera {self.device!r}: too long to preload (over "
                                f"{limit / 2**30:.1f} GiB); cut it or do not preload")
        self._cap.release()
        return frames

    def _read(self, position: int) -> NDArray[np.uint8] | None:
        """The next BGR frame of the device or file (None at its end)."""
        if self._preloaded is not None:
            if position >= len(self._preloaded) and self.loop:
                position %= len(self._preloaded)
            return self._preloaded[position] if position < len(self._preloaded) else None
        ok, bgr = self._cap.read()
        if (not ok or bgr is None) and self.loop:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, bgr = self._cap.read()
        return bgr if ok else None

    def start(self) -> CameraSource:
        """Start the capture thread."""
        self._thread.start()
        return self

    def _run(self) -> None:
        bgr: NDArray[np.uint8] | None = self._first
        period = 1.0 / self.fps
        next_t = time.perf_counter()
        while not self._stop.is_set():
            if bgr is None:
                bgr = self._read(self.captured)
                if bgr is None:
                    self.end_reason = ("end of the video" if self.is_file else
                                       "the camera stopped delivering frames")
                    break
            if self.is_file:  # a virtual camera delivers at its frame rate
                next_t += period
                time.sleep(max(0.0, next_t - time.perf_counter()))
            frame = CapturedFrame(self.captured, time.time(), time.perf_counter(),
                                  cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            with self._lock:
                self._latest = frame
                self.captured += 1
                self._lock.notify_all()
            bgr = None
        with self._lock:
            self.ended = True
            self._lock.notify_all()
        self._cap.release()

    def newest(self, after: int = -1, timeout: float = 1.0) -> CapturedFrame | None:
        """The newest frame with an index above ``after``; None when the source has ended.

        Waits up to ``timeout`` seconds for one; None also when none came in that time.
        """
        deadline = time.perf_counter() + timeout
        with self._lock:
            while self._latest is None or self._latest.index <= after:
                if self.ended:
                    return None
                left = deadline - time.perf_counter()
                if left <= 0:
                    self.end_reason = self.end_reason or f"no frame for {timeout:g} s"
                    return None
                self._lock.wait(left)
            return self._latest

    def stop(self) -> None:
        """Stop capturing."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        else:
            self._cap.release()


class StereoCamera:
    """A stereo pair: two sources, or one side-by-side source split down the middle.

    Args:
        left: The left (or side-by-side) source.
        right: The right source; None with ``side_by_side``.
        side_by_side: ``left`` carries both views, left half and right half.
    """

    def __init__(self, left: CameraSource, right: CameraSource | None = None,
                 side_by_side: bool = False) -> None:
        if side_by_side and right is not None:
            raise DataError("a side-by-side stream carries both views: give one camera")
        self.left, self.right, self.side_by_side = left, right, side_by_side
        w, h = left.size
        if side_by_side and w % 2:
            raise DataError(f"a side-by-side frame must have an even width, got {w}")
        self.size = (w // 2, h) if side_by_side else (w, h)
        if right is not None and right.size != left.size:
            raise DataError(f"left camera gives {left.size}, right {right.size}")

    @property
    def stereo(self) -> bool:
        """Whether there is a right view."""
        return self.side_by_side or self.right is not None

    def start(self) -> StereoCamera:
        """Start capturing."""
        self.left.start()
        if self.right is not None:
            self.right.start()
        return self

    def newest(self, after: int = -1, timeout: float = 1.0
               ) -> tuple[CapturedFrame, NDArray[np.uint8] | None] | None:
        """The newest left frame (index above ``after``) and its right view, or None at the end.

        With two devices the right view is the right camera's newest frame (devices without a
        hardware trigger are paired by time, newest to newest).
        """
        frame = self.left.newest(after, timeout)
        if frame is None:
            return None
        if self.side_by_side:
            w = self.size[0]
            left = CapturedFrame(frame.index, frame.capture_time, frame.capture_monotonic,
                                 np.ascontiguousarray(frame.rgb[:, :w]))
            return left, np.ascontiguousarray(frame.rgb[:, w:])
        if self.right is None:
            return frame, None
        other = self.right.newest(-1, timeout)
        if other is None:
            return None
        return frame, other.rgb

    @property
    def end_reason(self) -> str:
        """Why the stream ended ("" while running)."""
        return self.left.end_reason or (self.right.end_reason if self.right else "")

    def stop(self) -> None:
        """Stop every source."""
        self.left.stop()
        if self.right is not None:
            self.right.stop()
