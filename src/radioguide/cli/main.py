"""Entry point of the ``radioguide`` command."""

from __future__ import annotations

import typer

import radioguide
from radioguide.cli.acquire import acquire
from radioguide.cli.calibrate import calibrate_app
from radioguide.cli.depth import depth_app
from radioguide.cli.marker import marker_app
from radioguide.cli.run import demo, run
from radioguide.cli.seg import seg_app
from radioguide.cli.sensing import sensing_app
from radioguide.cli.sim import sim_app
from radioguide.cli.surface import surface
from radioguide.cli.track import track
from radioguide.cli.validate import validate_app

app = typer.Typer(name="radioguide", no_args_is_help=True, add_completion=False,
                  help="Radio-guided minimally invasive surgery: probe tracking, sensing area, "
                       "depth, AR, and a stereo-laparoscope phantom.")
app.add_typer(sim_app, name="sim")
app.add_typer(marker_app, name="marker")
app.command()(track)
app.command()(surface)
app.add_typer(sensing_app, name="sensing")
app.command()(run)
app.command()(demo)
app.add_typer(validate_app, name="validate")
app.add_typer(depth_app, name="depth")
app.add_typer(seg_app, name="seg")
app.command()(acquire)
app.add_typer(calibrate_app, name="calibrate")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"radioguide {radioguide.__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """Radio-guided surgery toolkit."""


if __name__ == "__main__":  # torchrun -m radioguide.cli.main (docs/depth.md)
    app()
