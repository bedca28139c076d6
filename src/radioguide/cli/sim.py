"""``radioguide sim``: phantom datasets and videos."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from radioguide.cli.common import handle_errors, progress_bar
from radioguide.sim.scene import LaparoscopeConfig, RenderSettings, SceneConfig

sim_app = typer.Typer(no_args_is_help=True, help="The synthetic stereo-laparoscope phantom.")


def _scene_config(width: int, height: int, baseline: float, fov: float,
                  jpeg: int | None = None, motion_blur: int = 1) -> SceneConfig:
    lap = LaparoscopeConfig(width=width, height=height, baseline_mm=baseline, fov_x_deg=fov)
    return replace(SceneConfig(), laparoscope=lap,
                   render=RenderSettings(jpeg_quality=jpeg, motion_blur_samples=motion_blur))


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
    overwrite: bool = typer.Option(False, help="Replace what is in a non-empty output folder."),
) -> None:
    """Write a phantom dataset with exact ground truth (native layout; Jerry/Coffbee export)."""
    from radioguide.sim.dataset import DatasetRequest, write_dataset

    request = DatasetRequest(preset=preset, frames=frames, seed=seed,
                             scene=_scene_config(width, height, baseline, fov),
                             structured_light=structured_light)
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
    overwrite: bool = typer.Option(False, help="Replace an existing video in the folder."),
) -> None:
    """Render a scanning session as stereo mp4 (left.mp4, right.mp4) plus gt.jsonl."""
    from radioguide.sim.video import write_video

    cfg = replace(_scene_config(width, height, 5.0, 70.0), probe_variant="marker", seed=seed)
    with progress_bar("sim video", frames) as update:
        path = write_video(cfg, Path(out), frames=frames, fps=fps, camera_motion_mm=camera_motion,
                           overwrite=overwrite, progress=update)
    typer.echo(f"wrote {frames} stereo frames to {path} (left.mp4, right.mp4, gt.jsonl)")
