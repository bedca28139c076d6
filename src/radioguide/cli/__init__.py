"""The ``radioguide`` command line (typer); a thin layer over the library."""

import sys

__all__ = ["main"]


def main() -> None:
    """Console-script entry point: a Ctrl-C even while the commands load exits 130, one line."""
    try:
        from radioguide.cli.main import app
    except KeyboardInterrupt:
        print("radioguide: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    app()
