"""The live branch of ``radioguide run --camera``."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

from radioguide.cli.session import SessionOptions, build_pipeline, igtl_streamer, write_report

# Live stereo surface updates every 10 frames (0.4 s at 25 f/s), not the recordings' 5: an
# update at 1280 x 720 costs ~15 ms of CPU per frame at 5, and on two cores the frame loop,
# the three recorders and the camera already share them (docs/ar.md, "Keeping up live").
LIVE_SURFACE_EVERY = 10


@dataclass(frozen=True)
class CameraOptions:
    """Where the live frames come from and when the session stops.

    Attributes:
        camera: A camera index (``0``), a stream URL, or a video file as a virtual camera.
        camera_right: The right camera of a stereo pair.
        side_by_side: One stream with left | right halves.
        max_frames: Stop after this many frames.
        duration: Stop after this many seconds.
        display: Show a window (None: when possible).
        loop: A video file as the camera starts again when it ends.
        counts: A count source URI or a counts CSV (None: no counts).
        count_offset_s: How late the readings come relative to the video, s.
        web: Serve the live view to a browser (:class:`radioguide.live.WebView`).
        web_port: Its port.
        web_host: The address it binds.
        preload: Decode a video file into memory before the session (a capture card's
            frames cost no decoding).
    """

    camera: str
    camera_right: str | None = None
    side_by_side: bool = False
    max_frames: int | None = None
    duration: float | None = None
    display: bool | None = None
    loop: bool = False
    counts: str | None = None
    count_offset_s: float = 0.0
    web: bool = False
    web_port: int = 8765
    web_host: str = "127.0.0.1"
    preload: bool = False


def _count_source(stack: ExitStack, cam: CameraOptions, out: Path
                  ) -> tuple[Any, Callable[[], dict[str, Any] | None], list[Any]]:
    """The live session's count source (entered on ``stack``), its summary, and its sinks.

    A URI is read live, every reading recorded in ``OUT/counts.csv``; a CSV file is handed out
    by its times on the session's clock. A source whose transport has ``observe`` (the
    phantom's ``sim://``) watches the session's outputs through a sink.

    Raises:
        DataError: If the source cannot be opened (at start-up), or the file does not parse.
    """
    if cam.counts is None:
        return None, lambda: {"source": None, "recorded": False}, []
    from radioguide.probe import is_stream_uri, open_count_source

    if not is_stream_uri(cam.counts):
        from radioguide.gamma import read_counts_csv
        from radioguide.runtime import TimedReadings

        readings = read_counts_csv(cam.counts)
        return TimedReadings(readings, cam.count_offset_s), lambda: {
            "source": cam.counts, "readings": len(readings),
            "offset_ms": 1000.0 * cam.count_offset_s, "recorded": False}, []
    from radioguide.probe import StreamCounts
    from radioguide.runtime import CallbackSink

    stream = open_count_source(cam.counts).start()
    observe = getattr(stream.transport, "observe", None)
    counts = stack.enter_context(StreamCounts(stream, cam.count_offset_s, out / "counts.csv"))
    typer.echo(f"counts: reading {stream.name}", err=True)
    return counts, lambda: {
        "source": stream.name, "readings": stream.received, "readings_used": counts.handed,
        "malformed_lines": stream.malformed, "offset_ms": 1000.0 * cam.count_offset_s,
        "link_events": [{"host_time_s": e.host_time_s, "message": e.message}
                        for e in stream.events], "notes": counts.notes, "recorded": True}, (
        [CallbackSink(observe)] if callable(observe) else [])


def _device(spec: str) -> int | str:
    return int(spec) if spec.isdigit() else spec


def run_live_camera(cam: CameraOptions, options: SessionOptions) -> None:
    """Open the camera(s), run the live session, write ``summary.json``.

    Raises:
        DataError: On a camera that does not open, frames that do not fit the calibration.
    """
    from radioguide.errors import DataError
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.live import CameraSource, StereoCamera, display_available, run_live
    from radioguide.marker import load_marker
    from radioguide.runtime import OutputSink, PipelineConfig, SessionControls
    from radioguide.runtime.replay import write_session_record
    from radioguide.utils.atomic import write_text_atomic
    from radioguide.utils.jsonio import dumps_clean

    marker_file = load_marker(options.marker)
    left = CameraSource(_device(cam.camera), loop=cam.loop, preload=cam.preload)
    right = (CameraSource(_device(cam.camera_right), loop=cam.loop, preload=cam.preload)
             if cam.camera_right is not None else None)
    cams = StereoCamera(left, right, cam.side_by_side)
    rig = load_stereo_calibration(options.calib, image_size=cams.size)
    if (rig.left.width, rig.left.height) != cams.size:
        raise DataError(f"the camera gives {cams.size[0]}x{cams.size[1]} frames but the "
                        f"calibration is for {rig.left.width}x{rig.left.height}")
    if not cams.stereo and options.depth_model is None:
        raise DataError("a mono camera needs --depth-model for the surface (or give "
                        "--camera-right or --side-by-side)")
    # live: surface updates run behind the frames instead of holding them up, every
    # LIVE_SURFACE_EVERY frames unless told otherwise
    config = PipelineConfig(tbr=options.tbr, surface_async=True,
                            background_cps=options.background_cps,
                            surface_every=(LIVE_SURFACE_EVERY if options.surface_every is None
                                           else options.surface_every))
    pipe, learned = build_pipeline(rig, marker_file, options, config, cams.stereo)
    show = display_available() if cam.display is None else cam.display
    if show and not display_available():
        raise DataError("no display (or OpenCV without GUI support): use --no-display")
    controls = SessionControls()
    with ExitStack() as stack:
        counts, count_summary, watchers = _count_source(stack, cam, options.out)
        streamer = igtl_streamer(stack, options, pipe)
        sinks: list[OutputSink] = [streamer] if streamer is not None else []
        sinks += watchers
        if cam.web:
            from radioguide.live import WebView

            web = WebView(cam.web_port, cam.web_host, controls,
                          lambda: {"background_cps": pipe.config.background_cps})
            sinks.append(web)
            typer.echo(f"live view: {web.url}", err=True)
        typer.echo(f"live: {cams.size[0]}x{cams.size[1]} at {left.fps:g} f/s; Ctrl-C stops",
                   err=True)
        status = getattr(counts, "status", None)
        stats = run_live(cams.start(), pipe, options.out, cam.max_frames, cam.duration,
                         display=show, sinks=sinks, counts=counts, controls=controls,
                         count_status=status)
    counts_info = count_summary()  # after the source closed: every reading it gave
    paused = any(e["action"] == "pause_recording" for e in controls.events)
    stats.written += write_session_record(
        options.out, options.calib, options.marker, marker_file.texture_path, {
            "inputs": {"left": "input_left.avi",
                       "right": "input_right.avi" if cams.stereo else None},
            "fps": left.fps, "size": list(cams.size),
            "pipeline": {"tbr": options.tbr, "background_cps": options.background_cps,
                         "surface_async": True,
                         "stereo_symmetric": pipe.config.stereo.symmetric},
            "models": {"depth_model": options.depth_model, "seg_model": options.seg_model,
                       "backend": options.backend},
            "counts": counts_info, "events": controls.events, "recording_paused": paused,
            "frames": stats.processed, "end_reason": stats.end_reason})
    explored = pipe.explored_map
    if explored is not None:
        from radioguide.gamma.export import save_gamma_map

        stats.written += save_gamma_map(explored, options.out)
    summary: dict[str, Any] = {
        "mode": "live", "camera": cam.camera, "camera_right": cam.camera_right,
        "side_by_side": cam.side_by_side, **options.model_summary(learned), **stats.summary(),
        "counts": counts_info, "events": controls.events,
        "background": {"measured_cps": pipe.config.background_cps,
                       "map_cps": (pipe.gamma_map.background() if pipe.gamma_map is not None
                                   else None)}}
    write_text_atomic(options.out / "summary.json", dumps_clean(summary, indent=2) + "\n")
    if stats.processed:
        stats.written.append(write_report(options.out, options.out / "input_left.avi",
                                          "radioguide live session"))
    lat = summary["latency_ms"]
    typer.echo(f"wrote {', '.join(str(p) for p in stats.written)} and "
               f"{options.out / 'summary.json'}: {stats.processed} frames, {stats.dropped} "
               f"dropped, latency median {lat['median']:.0f} ms, p95 {lat['p95']:.0f} ms "
               f"({stats.end_reason})")
