"""``radioguide marker``: design and print the dual-pattern marker."""

from __future__ import annotations

from pathlib import Path

import typer

from radioguide.cli.common import OVERWRITE, check_output, handle_errors

marker_app = typer.Typer(no_args_is_help=True, help="The dual-pattern probe marker.")


@marker_app.command("print")
@handle_errors
def print_marker(
    out: Path = typer.Option(..., help="Output folder."),
    radius: float = typer.Option(6.0, help="Probe radius, mm."),
    far: float = typer.Option(220.0, help="Largest camera-to-probe distance, mm."),
    focal: float = typer.Option(914.0, help="Laparoscope focal length, px."),
    lines: int = typer.Option(8, help="Feature lines around the probe (even)."),
    length: float = typer.Option(26.0, help="Axial length available for the marker, mm."),
    dpi: float = typer.Option(1200.0, help="Resolution of the printable PNG."),
    face_code: bool = typer.Option(True, help="Add a ring of dots on each end face "
                                   "(--no-face-code: the thesis design)."),
    body_length: float = typer.Option(35.0, help="Probe body length (the back face), mm."),
    cable_radius: float = typer.Option(1.75, help="Tether cable radius, mm."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Write a printable marker (PNG at DPI, SVG at scale, face discs) and its marker.json."""
    from radioguide.errors import ConfigError
    from radioguide.marker import MarkerDesign, write_marker

    check_output(out, folder=True, overwrite=overwrite)
    if not (dpi > 0 and focal > 0 and far > 0 and length > 0):
        raise ConfigError("--dpi, --focal, --far and --length must be positive")

    design = MarkerDesign.for_working_range(radius_mm=radius, far_mm=far, focal_px=focal,
                                            n_lines=lines, max_length_mm=length,
                                            face_code=face_code, body_length_mm=body_length,
                                            cable_radius_mm=cable_radius)
    path = write_marker(design, out, dpi=dpi)
    faces = f", face rings of {design.face_dots} dots" if design.face_code else ""
    typer.echo(f"wrote {path} ({len(design.features())} features, {design.n_lines} lines, "
               f"square {design.square_mm:.2f} mm, z {design.z_near_mm:.1f}-"
               f"{design.z_far_mm:.1f} mm{faces})")
