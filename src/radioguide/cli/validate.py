"""``radioguide validate``: validation studies on the phantom."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import typer

from radioguide.cli.common import OVERWRITE, check_output, handle_errors

validate_app = typer.Typer(no_args_is_help=True, help="Validation studies on the phantom.")


@validate_app.command("tracking")
@handle_errors
def tracking(
    out: Path = typer.Option(..., help="Output folder for report.md, results.json, plots."),
    seed: int = typer.Option(0, help="Random seed."),
    quick: bool = typer.Option(False, help="A small, fast study (smoke test)."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Reproduce the thesis's tracking validation (Tables 3.1-3.3) on the phantom."""
    check_output(out, folder=True, overwrite=overwrite)
    from dataclasses import replace

    from rich.console import Console

    from radioguide.phantom import TrackingStudy, TrackingStudyConfig
    from radioguide.phantom.tracking_report import write_tracking_report

    cfg = replace(TrackingStudyConfig.quick() if quick else TrackingStudyConfig(), seed=seed)
    console = Console(stderr=True)
    study = TrackingStudy(cfg)
    with console.status("tracking study") as status:
        results = study.run(lambda name: status.update(f"tracking study: {name}"))
    path = write_tracking_report(results, out, asdict(cfg))
    typer.echo(f"wrote {path}")
