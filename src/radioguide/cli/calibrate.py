"""``radioguide calibrate``: cameras (and their board), and the probe-to-video timing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from radioguide.cli.calibrate_camera import board, camera, probe, projector
from radioguide.cli.common import OVERWRITE, check_output, handle_errors

calibrate_app = typer.Typer(no_args_is_help=True, help="Calibrate a session's devices.")
calibrate_app.command("board")(board)
calibrate_app.command("camera")(camera)
calibrate_app.command("probe")(probe)
calibrate_app.command("projector")(projector)


def _without_offset(path: Path, readings: list[Any]) -> list[Any]:
    """A live session's recorded readings with the offset it applied added back."""
    from dataclasses import replace

    from radioguide.errors import DataError

    lines = [ln for ln in path.read_text(encoding="utf-8-sig").splitlines() if ln.strip()]
    header = lines[0].split(",") if lines else []
    if "offset_s" not in header:
        return readings
    col = header.index("offset_s")
    try:
        offsets = [float(ln.split(",")[col]) for ln in lines[1:]]
    except (IndexError, ValueError) as err:
        raise DataError(f"{path}: an unreadable offset_s value ({err})") from None
    if len(offsets) != len(readings):
        raise DataError(f"{path}: {len(offsets)} offset_s values for {len(readings)} readings")
    return [replace(r, time_s=r.time_s + off) for r, off in zip(readings, offsets, strict=True)]


@calibrate_app.command("sync")
@handle_errors
def sync(
    run: Path = typer.Option(..., "--run", help="The output folder of `radioguide run` on the "
                                                "recording (its frames.jsonl: poses, times)."),
    counts: Path = typer.Option(..., help="The recording's counts CSV (time_s, counts[, "
                                          "dwell_s]; a live session's counts.csv too)."),
    search_ms: float = typer.Option(500.0, "--search-ms", min=10.0,
                                    help="Search offsets from -this to +this, ms."),
    out: Path = typer.Option(Path("sync.json"), help="Where to write the estimate."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Estimate the probe-to-video offset (--count-offset-ms) from the counts.

    Record the probe passing over a source a few times and run `radioguide run` on it (without
    an offset: the poses do not depend on it). The offset is the one under which the count
    model best explains the counts from the tracked poses. A live session's counts.csv is read
    with the offset it applied taken back out.
    """
    import numpy as np

    from radioguide.errors import DataError
    from radioguide.gamma import read_counts_csv
    from radioguide.gamma.sync import estimate_count_offset
    from radioguide.utils.atomic import write_text_atomic
    from radioguide.utils.jsonio import dumps_clean, read_json_lines

    check_output(out, folder=False, overwrite=overwrite)
    lines = read_json_lines(run / "frames.jsonl")
    try:
        times = np.array([float(ln["time_s"]) for ln in lines])
        T = np.array([np.array(ln["T_cam_probe"], dtype=float) for ln in lines])
        hits = np.array([np.array(ln["point_cam_mm"], dtype=float) for ln in lines])
    except (KeyError, TypeError, ValueError):
        raise DataError(f"{run / 'frames.jsonl'}: not the frames of `radioguide run`") from None
    if T.shape[1:] != (4, 4) or hits.shape[1:] != (3,):
        raise DataError(f"{run / 'frames.jsonl'}: not the frames of `radioguide run`")
    readings = _without_offset(counts, read_counts_csv(counts))
    est = estimate_count_offset(times, T, hits, readings,
                                search_s=(-search_ms / 1000.0, search_ms / 1000.0))
    ms = 1000.0 * est.offset_s
    if est.contrast < 1.2:
        raise DataError("the counts do not constrain the offset (no offset explains them "
                        f"20 % better than any other: {est.contrast:.2f}): record the probe "
                        "passing over a source a few times")
    write_text_atomic(out, dumps_clean({
        "count_offset_ms": ms, "readings_used": est.readings, "contrast": est.contrast,
        "source_mm": est.source_mm, "offsets_ms": 1000.0 * est.offsets_s,
        "relative_residual": est.cost}, indent=2) + "\n")
    edge = abs(abs(ms) - search_ms) < 1.0
    typer.echo(f"count offset {ms:.0f} ms from {est.readings} readings (the best offset "
               f"explains them {est.contrast:.1f}x better than the worst): run with "
               f"--count-offset-ms {ms:.0f}; wrote {out}")
    if edge:
        typer.echo("note: the best offset is at the edge of the search: widen --search-ms",
                   err=True)
