"""``radioguide validate``: validation studies on the phantom."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import typer

from radioguide.cli.common import OVERWRITE, check_output, handle_errors
from radioguide.errors import ConfigError

validate_app = typer.Typer(no_args_is_help=True, help="Validation studies on the phantom.")


@validate_app.command("tracking")
@handle_errors
def tracking(
    out: Path = typer.Option(..., help="Output folder for report.md, results.json, plots."),
    seed: int = typer.Option(0, help="Random seed."),
    quick: bool = typer.Option(False, help="A small, fast study (smoke test)."),
    conditions: bool = typer.Option(
        True, "--conditions/--clean-only",
        help="Also track under the phantom's real imaging conditions (each degradation and "
             "all together); --clean-only runs the thesis's tables alone."),
    level: str = typer.Option("moderate", help="Severity of the degradations: mild, moderate "
                                               "or severe."),
    overwrite: bool = OVERWRITE,
) -> None:
    """The thesis's tracking validation (Tables 3.1-3.3) and real imaging conditions."""
    check_output(out, folder=True, overwrite=overwrite)
    from dataclasses import replace

    from rich.console import Console

    from radioguide.phantom import TrackingStudy, TrackingStudyConfig
    from radioguide.phantom.tracking_report import write_tracking_report

    if level not in ("mild", "moderate", "severe"):
        raise ConfigError(f"--level must be mild, moderate or severe, got {level!r}")
    cfg = replace(TrackingStudyConfig.quick() if quick else TrackingStudyConfig(), seed=seed,
                  conditions=conditions, condition_level=level)
    console = Console(stderr=True)
    study = TrackingStudy(cfg)
    with console.status("tracking study") as status:
        results = study.run(lambda name: status.update(f"tracking study: {name}"))
    path = write_tracking_report(results, out, asdict(cfg))
    typer.echo(f"wrote {path}")
