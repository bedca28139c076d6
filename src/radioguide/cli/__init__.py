"""The ``radioguide`` command line (typer); a thin layer over the library."""

import os
import sys

__all__ = ["main"]


def main() -> None:
    """Console-script entry point: a Ctrl-C even while the commands load exits 130, one line.

    FFmpeg's own messages are silenced (``OPENCV_FFMPEG_LOGLEVEL``, unless set): a damaged
    video makes it print thousands of lines, and the commands report what was decoded.
    """
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET, read at cv2 import
    try:
        from radioguide.cli.main import app
    except KeyboardInterrupt:
        print("radioguide: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    try:
        app()
    except SystemExit as exc:  # typer exits 130 without a word on a Ctrl-C outside a command
        from radioguide.cli.common import EXIT_INTERRUPTED, interrupt_said

        if exc.code == EXIT_INTERRUPTED and not interrupt_said():
            print("radioguide: interrupted", file=sys.stderr)
        raise
