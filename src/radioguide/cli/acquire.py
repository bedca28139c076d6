"""``radioguide acquire``: run the data-collection protocol (simulated rig or hardware)."""

from __future__ import annotations

from pathlib import Path

import typer

from radioguide.cli.common import check_output, handle_errors, progress_bar


@handle_errors
def acquire(
    protocol: Path = typer.Option(..., "--protocol", help="protocol.yaml (docs/acquisition.md)."),
    out: Path = typer.Option(..., "--out", help="Dataset folder; an interrupted session "
                             "resumes at the next pose with the same command."),
) -> None:
    """Capture light-on, laser-on, laser-off and structured light at every stage position."""
    from radioguide.acquisition import load_protocol, open_devices, run_protocol
    from radioguide.errors import DataError

    # a folder holding a session resumes it; any other non-empty folder is refused
    check_output(out, folder=True, overwrite=(out / "protocol.json").is_file())
    proto = load_protocol(protocol)

    def prompt(setup: int) -> None:
        try:
            typer.prompt(f"place the camera and probe for set-up {setup + 1} of "
                         f"{proto.setups}, then press Enter", default="", show_default=False)
        except (EOFError, typer.Abort):
            raise DataError("the hardware protocol needs an operator at the terminal to "
                            "place the set-ups (standard input is closed)") from None

    devices = open_devices(proto, prompt if proto.backend == "hardware" else None)
    total = proto.setups * proto.positions
    try:
        with progress_bar("acquire", total) as update:
            res = run_protocol(proto, devices, out, progress=update)
    finally:
        devices.close()
    for p in res.problems:
        typer.echo(f"note: {p}", err=True)
    typer.echo(f"{out}: {res.captured} poses captured now, {res.skipped} already there; "
               f"{res.labelled} labelled frames in the Jerry/Coffbee layout"
               + (f", {res.depth_maps} depth maps in depthGT/" if res.depth_maps else ""))
