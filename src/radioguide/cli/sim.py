"""``radioguide sim``: phantom datasets and videos."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from radioguide.cli.common import check_output, handle_errors, progress_bar
from radioguide.errors import DataError
from radioguide.sim.scene import LaparoscopeConfig, PhantomConfig, RenderSettings, SceneConfig

sim_app = typer.Typer(no_args_is_help=True, help="The synthetic stereo-laparoscope phantom.")


def _scene_config(width: int, height: int, baseline: float, fov: float,
                  jpeg: int | None = None, motion_blur: int = 1, exposure: float | None = None,
                  texture: Path | None = None, marker: Path | None = None) -> SceneConfig:
    for path in (texture, marker):
        if path is not None and not path.is_file():
            raise DataError(f"{path}: file not found")
    lap = LaparoscopeConfig(width=width, height=height, baseline_mm=baseline, fov_x_deg=fov)
    return replace(SceneConfig(), laparoscope=lap,
                   phantom=PhantomConfig(texture_path=str(texture) if texture else None),
                   marker_path=str(marker) if marker else None,
                   render=RenderSettings(jpeg_quality=jpeg, motion_blur_samples=motion_blur,
                                         exposure=exposure))


@sim_app.command()
@handle_errors
def dataset(
    preset: str = typer.Option(..., help="tracking | jerry | coffbee | session."),
    frames: int = typer.Option(..., help="Number of frames."),
    out: Path = typer.Option(..., help="Output folder (resumed if interrupted)."),
    seed: int = typer.Option(0, help="Random seed."),
    width: int = typer.Option(1280, help="Image width, px."),
    height: int = typer.Option(1024, help="Image height, px."),
    baseline: float = typer.Option(5.0, help="Stereo baseline, mm."),
    fov: float = typer.Option(70.0, help="Horizontal field of view, degrees."),
    structured_light: bool = typer.Option(False, help="Also render the structured-light stack."),
    texture: Path | None = typer.Option(None, help="Tissue image to use as the texture."),
    marker: Path | None = typer.Option(
        None, help="marker.json of the marker on the probe (tracking, session presets)."),
    exposure: float | None = typer.Option(None, help="Fixed exposure gain (default: auto)."),
    jpeg: int | None = typer.Option(None, min=1, max=100, help="JPEG-compress images (quality)."),
    motion_blur: int = typer.Option(1, min=1, help="Sub-frames per frame (session preset)."),
    camera_distance: tuple[float, float] = typer.Option(
        (40.0, 220.0), help="Camera-to-probe distance range, mm (tracking preset)."),
    probe_distance: tuple[float, float] = typer.Option(
        (20.0, 40.0), help="Probe-tip-to-tissue distance range, mm (tracking preset)."),
    stage_steps: int = typer.Option(
        10, min=1, help="Rotation-stage positions per set-up (jerry, coffbee presets)."),
    probe: str | None = typer.Option(
        None, help="Probe variant plain | marker (default: the preset's; jerry/coffbee: plain)."),
    overwrite: bool = typer.Option(False, help="Replace what is in a non-empty output folder."),
) -> None:
    """Write a phantom dataset with exact ground truth (native layout; Jerry/Coffbee export)."""
    from radioguide.sim.dataset import DatasetRequest, write_dataset
    from radioguide.sim.motion import PoseRanges

    # a folder of the same request resumes, so only what is never writable is checked here
    check_output(out, folder=True, overwrite=True)
    cfg = _scene_config(width, height, baseline, fov, jpeg, motion_blur, exposure, texture,
                        marker)
    ranges = PoseRanges(probe_distance_mm=probe_distance, camera_distance_mm=camera_distance)
    request = DatasetRequest(preset=preset, frames=frames, seed=seed, scene=cfg,
                             structured_light=structured_light,
                             ranges=ranges if ranges != PoseRanges() else None,
                             stage_steps=stage_steps, probe=probe)
    with progress_bar(f"sim {preset}", frames) as update:
        path = write_dataset(request, out, overwrite=overwrite, progress=update)
    typer.echo(f"wrote {frames} frames to {path}")


@sim_app.command()
@handle_errors
def video(
    out: str = typer.Option(..., help="Output folder."),
    frames: int = typer.Option(100, help="Number of frames."),
    seed: int = typer.Option(0, help="Random seed."),
    fps: float = typer.Option(25.0, help="Frame rate, frames/s."),
    width: int = typer.Option(1280, help="Image width, px."),
    height: int = typer.Option(1024, help="Image height, px."),
    camera_motion: float = typer.Option(0.0, help="Slow camera drift amplitude, mm."),
    overwrite: bool = typer.Option(False, help="Replace the files of a non-empty folder."),
) -> None:
    """Render a scanning session as stereo mp4 (left.mp4, right.mp4) plus gt.jsonl."""
    from radioguide.sim.video import write_video

    check_output(Path(out), folder=True, overwrite=overwrite)
    cfg = replace(_scene_config(width, height, 5.0, 70.0), probe_variant="marker", seed=seed)
    with progress_bar("sim video", frames) as update:
        path = write_video(cfg, Path(out), frames=frames, fps=fps, camera_motion_mm=camera_motion,
                           overwrite=overwrite, progress=update)
    typer.echo(f"wrote {frames} stereo frames to {path} (left.mp4, right.mp4, gt.jsonl)")


@sim_app.command("board-views")
@handle_errors
def board_views(
    out: Path = typer.Option(..., help="Output folder: left/, right/ and truth.yaml."),
    board_kind: str = typer.Option("chessboard", "--board", help="chessboard or charuco."),
    inner: str = typer.Option("9x6", help="Inner corners COLSxROWS."),
    square_mm: float = typer.Option(5.0, "--square-mm", help="Square side, mm."),
    views: int = typer.Option(20, min=1, help="Sharp, distinct views."),
    stereo: bool = typer.Option(True, help="Render the right camera too."),
    width: int = typer.Option(1280, help="Image width, px."),
    height: int = typer.Option(720, help="Image height, px."),
    fov: float = typer.Option(70.0, help="Horizontal field of view, degrees."),
    k1: float = typer.Option(-0.3, help="Radial distortion k1 of both cameras."),
    seed: int = typer.Option(0, help="Random seed."),
    overwrite: bool = typer.Option(False, help="Replace the files of a non-empty folder."),
) -> None:
    """Render a board filmed for calibration at known intrinsics (the truth in truth.yaml).

    Try `radioguide calibrate camera` on it (docs/calibration.md).
    """
    from radioguide.calibration.board import CalibrationBoard, parse_inner
    from radioguide.sim.board import write_board_views

    check_output(out, folder=True, overwrite=overwrite)
    board = CalibrationBoard(board_kind, parse_inner(inner), square_mm)  # type: ignore[arg-type]
    lap = LaparoscopeConfig(width=width, height=height, fov_x_deg=fov, toe_in_deg=0.5,
                            distortion=(k1, 0.4 * k1 * k1, 0.0, 0.0, 0.0))
    with progress_bar("sim board-views", 1) as update:
        write_board_views(out, board, lap.rig(), views, seed=seed, stereo=stereo,
                          progress=update)
    typer.echo(f"wrote {views + 3} views of the {board.describe()} to {out}"
               f"{' (left/, right/)' if stereo else ' (left/)'} and the truth to "
               f"{out / 'truth.yaml'}")


@sim_app.command("contact-sheet")
@handle_errors
def contact_sheet_cmd(
    out: Path = typer.Option(..., help="Output PNG."),
    background: Path | None = typer.Option(
        None, help="A tissue image or video in place of the phantom's tissue."),
    seed: int = typer.Option(0, help="Random seed (view and degradations)."),
    width: int = typer.Option(640, help="Image width, px."),
    height: int = typer.Option(512, help="Image height, px."),
    marker: Path | None = typer.Option(None, help="marker.json of the marker on the probe."),
    overwrite: bool = typer.Option(False, help="Replace an existing file."),
) -> None:
    """Every imaging degradation at every severity on one probe view (docs/phantom.md)."""
    from radioguide.sim.contact_sheet import contact_sheet
    from radioguide.sim.degrade import Background
    from radioguide.utils.atomic import write_png_atomic

    check_output(out, folder=False, overwrite=overwrite)
    if background is not None:
        Background(background, (16, 16))  # a missing or unreadable file: one line, exit 2
    config = _scene_config(width, height, 5.0, 70.0, marker=marker)
    with progress_bar("sim contact-sheet", 1) as update:
        sheet = contact_sheet(config, str(background) if background else None, seed,
                              progress=lambda done, total: update(done, total))
    write_png_atomic(out, sheet)
    typer.echo(f"wrote {out} ({sheet.shape[1]}x{sheet.shape[0]})")
