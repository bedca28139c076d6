"""Shared CLI plumbing: one-line errors with exit code 2, and progress bars."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from radioguide.errors import RadioguideError

if TYPE_CHECKING:
    from radioguide.geometry.stereo import StereoRig
    from radioguide.utils.frames import FrameSource

__all__ = ["EXIT_BAD_INPUT", "fail", "handle_errors", "open_recording", "parse_window",
           "progress_bar", "read_frames"]

EXIT_BAD_INPUT = 2
F = TypeVar("F", bound=Callable[..., Any])


def fail(message: str) -> typer.Exit:
    """Print ``radioguide: error: message`` on stderr and return the exit to raise."""
    print(f"radioguide: error: {message}", file=sys.stderr)
    return typer.Exit(EXIT_BAD_INPUT)


def handle_errors(func: F) -> F:
    """Turn radioguide's own errors (bad input) into one line on stderr and exit code 2."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except RadioguideError as exc:
            raise fail(str(exc)) from None
        except KeyboardInterrupt:
            print("radioguide: interrupted; finished files are kept, rerun to resume",
                  file=sys.stderr)
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]


def parse_window(text: str) -> tuple[float, float]:
    """``"START:END"`` (seconds) as two floats.

    Raises:
        DataError: If the text is not two numbers separated by a colon.
    """
    from radioguide.errors import DataError

    start, sep, end = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return float(start), float(end)
    except ValueError:
        raise DataError(f"expected START:END in seconds, got {text!r}") from None


@contextmanager
def progress_bar(description: str, total: int) -> Iterator[Callable[[int, int], None]]:
    """A rich progress bar on stderr; yields ``update(done, total)``."""
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeRemainingColumn())
    with Progress(*columns, transient=False) as progress:
        task = progress.add_task(description, total=total)

        def update(done: int, total_: int) -> None:
            progress.update(task, completed=done, total=total_)

        yield update


def open_recording(left: Path, right: Path | None, calib: Path, fps: float
                   ) -> tuple[FrameSource, FrameSource | None, StereoRig]:
    """Open left (and right) videos or folders with their calibration, checking they agree.

    Raises:
        DataError: Frames of another size than the calibration, or left and right of
            different length.
        CalibrationError: A missing or malformed calibration.
    """
    from radioguide.errors import DataError
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.utils.frames import FrameSource

    src_l = FrameSource(left, fps=fps)
    rig = load_stereo_calibration(calib, image_size=src_l.size)
    if rig.left.size != src_l.size:
        raise DataError(f"{left}: frames are {src_l.size[0]}x{src_l.size[1]} but the "
                        f"calibration is for {rig.left.width}x{rig.left.height}")
    src_r = None
    if right is not None:
        src_r = FrameSource(right, fps=fps)
        if src_r.size != rig.right.size:
            raise DataError(f"{right}: frames are {src_r.size[0]}x{src_r.size[1]} but the "
                            f"calibration is for {rig.right.width}x{rig.right.height}")
        if src_l.count and src_r.count and src_l.count != src_r.count:
            raise DataError(f"left has {src_l.count} frames, right has {src_r.count}")
    return src_l, src_r, rig


def read_frames(path: Path) -> list:
    """``[(name, rgb)]`` of an image file, an image folder or a video (all in memory)."""
    import cv2

    from radioguide.errors import DataError
    from radioguide.utils.frames import IMAGE_SUFFIXES, FrameSource

    if path.is_file() and path.suffix.lower() in IMAGE_SUFFIXES:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise DataError(f"{path}: unreadable image")
        return [(path.stem, img[..., ::-1].copy())]
    return [(f"{i:05d}", rgb) for i, _, rgb in FrameSource(path)]
