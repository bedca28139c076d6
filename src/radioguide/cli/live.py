"""The live branch of ``radioguide run --camera``."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path

import typer


def _device(spec: str) -> int | str:
    return int(spec) if spec.isdigit() else spec


def run_live_camera(camera: str, camera_right: str | None, side_by_side: bool, calib: Path,
                    marker: Path, out: Path, tbr: float, max_frames: int | None,
                    duration: float | None, display: bool | None, igtl: bool, igtl_port: int,
                    igtl_host: str, igtl_image_every: int, depth_model: Path | None = None,
                    seg_model: Path | None = None, backend: str = "torch",
                    background_cps: float | None = None, loop: bool = False) -> None:
    """Open the camera(s), run the live session, write ``summary.json``.

    Raises:
        DataError: On a camera that does not open, frames that do not fit the calibration.
    """
    from radioguide.cli.run import learned_models
    from radioguide.errors import DataError
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.live import CameraSource, StereoCamera, display_available, run_live
    from radioguide.marker import load_marker
    from radioguide.pipeline import ArPipeline, PipelineConfig
    from radioguide.utils.atomic import write_text_atomic
    from radioguide.utils.jsonio import dumps_clean

    design = load_marker(marker).design
    left = CameraSource(_device(camera), loop=loop)
    right = CameraSource(_device(camera_right), loop=loop) if camera_right is not None else None
    cams = StereoCamera(left, right, side_by_side)
    rig = load_stereo_calibration(calib, image_size=cams.size)
    if (rig.left.width, rig.left.height) != cams.size:
        raise DataError(f"the camera gives {cams.size[0]}x{cams.size[1]} frames but the "
                        f"calibration is for {rig.left.width}x{rig.left.height}")
    if not cams.stereo and depth_model is None:
        raise DataError("a mono camera needs --depth-model for the surface (or give "
                        "--camera-right or --side-by-side)")
    network, segmenter = learned_models(rig, depth_model, seg_model, backend, cams.stereo)
    show = display_available() if display is None else display
    if show and not display_available():
        raise DataError("no display (or OpenCV without GUI support): use --no-display")
    # live: surface updates run behind the frames instead of holding them up
    pipe = ArPipeline(rig, design, PipelineConfig(tbr=tbr, surface_async=True,
                                                  background_cps=background_cps),
                      depth_network=network, segmenter=segmenter)
    with ExitStack() as stack:
        on_frame = None
        if igtl:
            from radioguide.igtl import IgtlServer, PipelineStreamer

            server = stack.enter_context(IgtlServer(igtl_port, igtl_host))
            streamer = PipelineStreamer(server, image_every=igtl_image_every)
            on_frame = streamer.send
            typer.echo(f"OpenIGTLink server on {server.host}:{server.port}", err=True)
        typer.echo(f"live: {cams.size[0]}x{cams.size[1]} at {left.fps:g} f/s; Ctrl-C stops",
                   err=True)
        stats = run_live(cams.start(), pipe, out, max_frames, duration, on_frame, show)
    pipe.finish()  # waits for a running background surface update and stops its thread
    summary = {"mode": "live", "camera": camera, "camera_right": camera_right,
               "side_by_side": side_by_side,
               "backend": backend if (network or segmenter) else "none",
               "surface_source": (f"network {depth_model} ({backend})" if network
                                  else "stereo SGBM + WLS"),
               **stats.summary()}
    write_text_atomic(out / "summary.json", dumps_clean(summary, indent=2) + "\n")
    lat = summary["latency_ms"]
    typer.echo(f"wrote {', '.join(str(p) for p in stats.written)} and {out / 'summary.json'}: "
               f"{stats.processed} frames, {stats.dropped} dropped, latency median "
               f"{lat['median']:.0f} ms, p95 {lat['p95']:.0f} ms ({stats.end_reason})")
