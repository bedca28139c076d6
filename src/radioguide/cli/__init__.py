"""The ``radioguide`` command line (typer); a thin layer over the library."""

import os
import signal
import sys

__all__ = ["main"]


def main() -> None:
    """Console-script entry point: a Ctrl-C even while the commands load exits 130, one line.

    Once the command is over a Ctrl-C is ignored: its outputs are written.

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
    except KeyboardInterrupt:  # a Ctrl-C in typer's own code, around the command
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print("radioguide: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    except SystemExit as exc:  # typer exits 130 without a word on a Ctrl-C outside a command
        # the command is over, its outputs written: a Ctrl-C from now on would only kill the
        # interpreter's shutdown by the signal (exit -2, no word)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        from radioguide.cli.common import EXIT_INTERRUPTED, interrupt_said

        if exc.code == EXIT_INTERRUPTED and not interrupt_said():
            print("radioguide: interrupted", file=sys.stderr)
        raise
