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
    from radioguide.geometry.camera import PinholeCamera
    from radioguide.geometry.stereo import StereoRig
    from radioguide.utils.frames import FrameSource

__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "OVERWRITE", "check_output", "decoding_notes",
           "fail", "handle_errors", "interrupt_said", "interrupted", "open_recording",
           "parse_window", "progress_bar", "read_frames"]

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
F = TypeVar("F", bound=Callable[..., Any])

# The optional dependencies of radioguide's extras: a command that needs one says what to install.
EXTRA_OF_MODULE = {"torch": "learn", "torchvision": "learn", "timm": "learn", "onnx": "learn",
                   "onnxruntime": "learn", "onnxscript": "learn", "tensorboard": "learn",
                   "pycolmap": "sfm"}

OVERWRITE = typer.Option(False, "--overwrite",
                         help="Replace the files of an existing output (else: exit 2).")


def fail(message: str) -> typer.Exit:
    """Print ``radioguide: error: message`` on stderr and return the exit to raise."""
    print(f"radioguide: error: {message}", file=sys.stderr)
    return typer.Exit(EXIT_BAD_INPUT)


_INTERRUPT_SAID: list[bool] = []


def interrupted(detail: str = "finished files are kept") -> typer.Exit:
    """Print the one line of a Ctrl-C and return the exit (130) to raise."""
    print(f"radioguide: interrupted; {detail}", file=sys.stderr)
    _INTERRUPT_SAID.append(True)
    return typer.Exit(EXIT_INTERRUPTED)


def interrupt_said() -> bool:
    """Whether this process has printed the line of a Ctrl-C."""
    return bool(_INTERRUPT_SAID)


def _is_interrupt(exc: BaseException) -> bool:
    """A KeyboardInterrupt, or an error a Ctrl-C caused.

    Ctrl-C in compiled code or in a class body being made comes back wrapped: numba raises a
    SystemError, Python a RuntimeError ("Error calling __set_name__", e.g. while a lazily
    imported package defines its classes), each caused by the KeyboardInterrupt.
    """
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__  # type: ignore[assignment]
    return False


def handle_errors(func: F) -> F:
    """One line on stderr for bad input, a file-system error or a missing extra, or Ctrl-C.

    Bad input, a file-system error and a missing extra (what to install) exit with 2, Ctrl-C
    with 130.

    Bad input is radioguide's own :class:`~radioguide.errors.RadioguideError`; a path that
    cannot be read or written (``OSError``) is reported with its file name.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except RadioguideError as exc:
            raise fail(str(exc)) from None
        except ModuleNotFoundError as exc:
            top = (exc.name or "").split(".")[0]
            if top not in EXTRA_OF_MODULE:
                raise
            raise fail(f"this needs {top}, which is not installed: pip install "
                       f"'radioguide[{EXTRA_OF_MODULE[top]}]'") from None
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename else ""
            raise fail(f"{where}{exc.strerror or exc}") from None
        except (KeyboardInterrupt, Exception) as exc:
            if not _is_interrupt(exc):
                raise
            raise interrupted() from None

    return wrapper  # type: ignore[return-value]


def check_output(path: Path, folder: bool, overwrite: bool = False) -> None:
    """Check an output path before any work is done, creating nothing.

    Args:
        path: The output folder or file.
        folder: Whether it is a folder (else a file).
        overwrite: Whether existing contents may be replaced.

    Raises:
        DataError: If a folder is a file or a file a folder, the output exists (a non-empty
            folder, or a file) without ``overwrite``, a parent is a file, or nothing can be
            written where it would go.
    """
    import os
    import tempfile

    from radioguide.errors import DataError

    if path.exists():
        if folder and not path.is_dir():
            raise DataError(f"{path}: exists and is a file, not a folder")
        if not folder and path.is_dir():
            raise DataError(f"{path}: is a folder; give a file name")
        if not overwrite and (not folder or any(path.iterdir())):
            raise DataError(f"{path}: {'folder is not empty' if folder else 'exists'} (use "
                            f"--overwrite to replace {'its files' if folder else 'it'})")
    base = path if path.is_dir() else path.parent
    while not base.exists() and not base.is_symlink() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise DataError(f"{path}: {base} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".radioguide-write-check.", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise DataError(f"{path}: cannot write in {base} ({exc.strerror or exc})") from None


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


def open_recording(left: Path, right: Path | None, calib: Path, fps: float,
                   need_rig: bool = False
                   ) -> tuple[FrameSource, FrameSource | None, PinholeCamera, StereoRig | None]:
    """Open left (and right) videos or folders with their calibration, checking they agree.

    Args:
        left: The left (or only) video or image folder.
        right: The right one, or None.
        calib: The calibration file: stereo, or with no ``right`` and no ``need_rig`` also a
            one-camera file (``M1 D1``).
        fps: Frame rate of an image folder.
        need_rig: The caller needs the stereo rig even without a right video.

    Returns:
        The frame sources, the left camera and the rig (None for a one-camera file).

    Raises:
        DataError: Frames of another size than the calibration, or left and right of
            different length.
        CalibrationError: A missing or malformed calibration, or a one-camera file where the
            rig is needed.
    """
    from radioguide.errors import DataError
    from radioguide.geometry.stereo import (
        is_stereo_calibration,
        load_camera_calibration,
        load_stereo_calibration,
    )
    from radioguide.utils.frames import FrameSource

    src_l = FrameSource(left, fps=fps)
    rig = None
    if right is not None or need_rig or is_stereo_calibration(calib):
        rig = load_stereo_calibration(calib, image_size=src_l.size)
        camera = rig.left
    else:
        camera = load_camera_calibration(calib, image_size=src_l.size)
    if camera.size != src_l.size:
        raise DataError(f"{left}: frames are {src_l.size[0]}x{src_l.size[1]} but the "
                        f"calibration is for {camera.width}x{camera.height}")
    src_r = None
    if right is not None:
        assert rig is not None
        src_r = FrameSource(right, fps=fps)
        if src_r.size != rig.right.size:
            raise DataError(f"{right}: frames are {src_r.size[0]}x{src_r.size[1]} but the "
                            f"calibration is for {rig.right.width}x{rig.right.height}")
        # a video header's count is not trusted (a damaged file announces what it lacks): the
        # frame loops compare the frames really decoded; image folders are counted exactly
        if src_l.count_is_exact and src_r.count_is_exact and src_l.count != src_r.count:
            raise DataError(f"left has {src_l.count} frames, right has {src_r.count}")
    return src_l, src_r, camera, rig


def decoding_notes(path: Path, announced: int, decoded: int, stopped: bool = False
                   ) -> list[str]:
    """A note when a video decodes fewer frames than its header announces (a damaged file).

    Args:
        path: The video.
        announced: Frames its header gives (0: unknown).
        decoded: Frames that were read.
        stopped: The reading was stopped on purpose (no note).
    """
    if stopped or not announced or decoded >= announced:
        return []
    return [f"{path}: decoded {decoded} of the {announced} frames its header announces (a "
            f"damaged or truncated file?)"]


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
