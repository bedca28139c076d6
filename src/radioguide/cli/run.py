"""``radioguide demo`` and ``radioguide run``: the main job, on the phantom or on recordings."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import Any

import typer

from radioguide.cli.common import (
    OVERWRITE,
    check_output,
    decoding_notes,
    handle_errors,
    interrupted,
    open_recording,
    parse_window,
    progress_bar,
)
from radioguide.cli.session import (
    SessionOptions,
    build_pipeline,
    igtl_summary,
    output_sinks,
    write_report,
)


def _print_summary(title: str, rows: list[tuple[str, str]]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    table.add_column("")
    table.add_column("value", justify="right")
    for a, b in rows:
        table.add_row(a, b)
    Console().print(table)


@handle_errors
def demo(out: Path = typer.Option(Path("demo_out"), help="Output folder."),
         frames: int = typer.Option(200, min=10, help="Video frames of the sweep (25 per "
                                                      "second; the revisits add theirs)."),
         seed: int = typer.Option(0, help="Random seed."),
         width: int = typer.Option(640, min=160, help="Image width, px."),
         height: int = typer.Option(512, min=128, help="Image height, px."),
         camera_motion: float = typer.Option(0.0, min=0.0,
                                             help="Camera drift amplitude, mm (0: still)."),
         background_s: float = typer.Option(
             10.0, min=0.0, help="Background reading over normal tissue before the scan, s "
             "(0: the map estimates the background from the scan)."),
         probe_tilt: float = typer.Option(40.0, min=0.0, max=80.0,
                                          help="The probe's lean from the tissue normal, "
                                               "degrees."),
         revisits: int = typer.Option(2, min=0, help="Places the probe returns to after the "
                                                     "sweep, where it counted highest (0: "
                                                     "none)."),
         overwrite: bool = OVERWRITE,
         ) -> None:
    """Simulate a scanning session with hidden sources and run the whole pipeline on it.

    Writes ar.mp4 (the AR view), frames.jsonl, report.html, summary.json and gamma_map.*, and
    the session's inputs: left.mp4, right.mp4, calibration.yaml, marker/marker.json,
    counts.csv and truth.json (the sources), from which `radioguide run` can redo it.
    """
    from radioguide.gamma.export import save_gamma_map
    from radioguide.phantom.demo import (
        DemoConfig,
        input_video_sinks,
        run_demo,
        write_session_inputs,
    )
    from radioguide.phantom.report import write_demo_report
    from radioguide.utils.atomic import write_text_atomic
    from radioguide.utils.jsonio import dumps_clean
    from radioguide.utils.video import Mp4Writer

    check_output(out, folder=True, overwrite=overwrite)
    cfg = DemoConfig(frames=frames, seed=seed, width=width, height=height,
                     camera_motion_mm=camera_motion, background_s=background_s,
                     probe_tilt_deg=probe_tilt, revisits=revisits)
    with progress_bar("demo", frames) as update:
        res = run_demo(cfg, progress=update, sinks=input_video_sinks(cfg, out))
    write_session_inputs(res, out)
    with Mp4Writer(out / "ar.mp4", cfg.fps, (width, height)) as video:
        for o in res.outputs:
            assert o.image is not None
            video.write(o.image)
    write_text_atomic(out / "frames.jsonl",
                      "".join(dumps_clean(o.to_json()) + "\n" for o in res.outputs))
    summary = write_demo_report(res, out / "report.html")
    explored = res.pipeline.explored_map
    if explored is not None:
        save_gamma_map(explored, out)
    write_text_atomic(out / "summary.json", dumps_clean(summary, indent=2) + "\n")
    rows = [("frames", str(summary["frames"])),
            ("probe detected", f"{summary['detection_rate']:.1%}"),
            ("sensing error (median)", f"{summary['sensing_err_mm_median']:.2f} mm / "
                                       f"{summary['sensing_err_px_median']:.1f} px"),
            ("background reading", "none" if summary["background_reading_cps"] is None
             else f"{summary['background_reading_cps']:.1f} cps"),
            ("hot spots", str(summary["hot_spots"]))]
    rows += [(f"source {s['source']} ({s['depth_mm']:.0f} mm deep) to nearest hot spot",
              f"{s['nearest_hot_spot_mm']:.1f} mm") for s in summary["sources"]]
    rows.append(("pipeline", f"{summary['pipeline_fps']:.1f} frames/s"))
    _print_summary("radioguide demo", rows)
    typer.echo(f"wrote {out}/ar.mp4, report.html, frames.jsonl, summary.json, gamma_map.*; "
               f"the inputs: left.mp4, right.mp4, calibration.yaml, marker/, counts.csv, "
               f"truth.json")


@handle_errors
def run(
    left: Path | None = typer.Option(None, help="Left (or only) video or image folder."),
    right: Path | None = typer.Option(None, help="Right video or folder (stereo surface)."),
    calib: Path | None = typer.Option(None, help="Calibration YAML (OpenCV FileStorage, M1 D1 "
                                                 "...); needed but with --replay."),
    marker: Path | None = typer.Option(None, help="marker.json of the probe's marker; needed "
                                                  "but with --replay."),
    counts: str | None = typer.Option(
        None, help="Counts CSV (time_s, counts[, dwell_s]) or, live, a count source URI: "
                   "serial:///dev/ttyUSB0?baud=115200, tcp://HOST:PORT, "
                   "tcp-listen://127.0.0.1:PORT, udp://127.0.0.1:PORT, follow:FILE "
                   "(option format=auto|counts|time,counts|time,counts,dwell|REGEX)."),
    count_offset_ms: float = typer.Option(
        0.0, "--count-offset-ms",
        help="How late the probe's readings come relative to the video, ms (probe unit and "
             "capture latency)."),
    surface_dir: Path | None = typer.Option(None, "--surface",
                                            help="A fixed surface (from `radioguide surface`);"
                                                 " needed for mono recordings."),
    out: Path = typer.Option(..., help="Output folder: ar.mp4, frames.jsonl, summary.json."),
    fps: float = typer.Option(25.0, help="Frame rate of an image folder."),
    tbr: float = typer.Option(2.0, min=1.0, help="Hot-spot target-to-background ratio."),
    background_cps: float | None = typer.Option(
        None, "--background-cps", min=0.001,
        help="Background count rate measured over normal tissue, cps (default: estimated "
             "from the map)."),
    background_window: str | None = typer.Option(
        None, "--background-window", metavar="START:END",
        help="Seconds of the counts file when the probe counted over normal tissue: their "
             "rate is the background."),
    camera_moves: bool = typer.Option(False, help="Register every frame to the first (the "
                                                  "camera moves; stereo only); the map grows "
                                                  "with the tissue the camera rests on."),
    depth_model: Path | None = typer.Option(None, help="A trained depth checkpoint (`radioguide "
                                                       "depth train`) as the surface source."),
    network_baseline_mm: float | None = typer.Option(
        None, "--network-baseline-mm", min=0.1,
        help="One camera with --depth-model: the baseline of the stereo rig the network was "
             "trained on, mm (its depth is in that rig's scale)."),
    seg_model: Path | None = typer.Option(None, help="A trained tool segmenter (`radioguide seg "
                                                     "train`): no gamma map over instruments."),
    backend: str = typer.Option("torch", help="Backend of the learned models: torch or onnx."),
    surface_every: int | None = typer.Option(
        None, "--surface-every", min=0, help="Recompute the stereo or learned surface every N "
        "frames (0: only the first frame's; default: 5, live 10)."),
    igtl: bool = typer.Option(False, "--igtl", help="Stream to 3D Slicer over OpenIGTLink "
                                                    "(docs/slicer.md)."),
    igtl_port: int = typer.Option(18944, "--igtl-port", min=0, max=65535,
                                  help="OpenIGTLink port."),
    igtl_host: str = typer.Option("127.0.0.1", "--igtl-host",
                                  help="Address to bind (0.0.0.0: every interface)."),
    igtl_image_every: int = typer.Option(5, "--igtl-image-every", min=0,
                                         help="Send the AR view every N frames (0: never)."),
    camera: str | None = typer.Option(None, "--camera", help="Live: a camera index (0), a "
                                      "stream URL, or a video file as a virtual camera."),
    camera_right: str | None = typer.Option(None, "--camera-right",
                                            help="Live: the right camera of a stereo pair."),
    side_by_side: bool = typer.Option(False, "--side-by-side",
                                      help="Live: one stream with left | right halves."),
    max_frames: int | None = typer.Option(None, "--max-frames", min=1,
                                          help="Live: stop after this many frames."),
    duration: float | None = typer.Option(None, "--duration", min=0.1,
                                          help="Live: stop after this many seconds."),
    display: bool | None = typer.Option(None, "--display/--no-display",
                                        help="Live: show a window (default: when possible)."),
    loop: bool = typer.Option(False, "--loop", help="Live: a video file as the camera starts "
                              "again when it ends (soak tests)."),
    preload: bool = typer.Option(False, "--camera-preload", help="Live: a video file as the "
                                 "camera is decoded into memory first, so that, as from a "
                                 "capture card, its frames cost no decoding (benchmarks)."),
    web: bool = typer.Option(False, "--web", help="Live: serve the view to a browser (AR "
                             "video, count rate, tracking, controls)."),
    web_port: int = typer.Option(8765, "--web-port", min=0, max=65535,
                                 help="Live: the web view's port."),
    web_host: str = typer.Option("127.0.0.1", "--web-host",
                                 help="Live: the web view's address (0.0.0.0: every "
                                      "interface)."),
    replay: Path | None = typer.Option(None, "--replay", metavar="SESSION_DIR",
                                       help="Redo a recorded live session (its --out folder):"
                                            " the same frames.jsonl."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Run tracking, sensing area, gamma map and AR view on recordings or a live camera."""
    from radioguide.errors import DataError

    if sum(x is not None for x in (left, camera, replay)) != 1:
        raise DataError("give one of --left (a recording), --camera (live) or --replay "
                        "(a recorded live session)")
    check_output(out, folder=True, overwrite=overwrite)
    if replay is not None:
        from radioguide.cli.replay import run_replay

        run_replay(replay, out, SessionOptions(Path(), Path(), out, igtl=igtl,
                                               igtl_port=igtl_port, igtl_host=igtl_host,
                                               igtl_image_every=igtl_image_every))
        return
    if calib is None or marker is None:
        raise DataError("give --calib and --marker")
    options = SessionOptions(calib, marker, out, tbr, background_cps, depth_model, seg_model,
                             backend, igtl, igtl_port, igtl_host, igtl_image_every,
                             network_baseline_mm, surface_every)
    if camera is not None:
        from radioguide.cli.live import CameraOptions, run_live_camera

        run_live_camera(CameraOptions(camera, camera_right, side_by_side, max_frames, duration,
                                      display, loop, counts, count_offset_ms / 1000.0, web,
                                      web_port, web_host, preload), options)
        return
    assert left is not None
    from radioguide.probe import is_stream_uri

    if counts is not None and is_stream_uri(counts):
        raise DataError(f"--counts {counts}: a live count source needs --camera (a recording "
                        f"takes a counts CSV)")
    _run_recording(left, right, Path(counts) if counts is not None else None, surface_dir, fps,
                   background_window, camera_moves, options, count_offset_ms / 1000.0)


def _run_recording(left: Path, right: Path | None, counts: Path | None,
                   surface_dir: Path | None, fps: float, background_window: str | None,
                   camera_moves: bool, options: SessionOptions, offset_s: float = 0.0) -> None:
    """The recording branch of :func:`run`: the session, then ``summary.json``."""
    from dataclasses import replace

    import numpy as np

    from radioguide.errors import DataError
    from radioguide.gamma import align_to_frames, background_rate, read_counts_csv
    from radioguide.marker import load_marker
    from radioguide.runtime import (
        FrameCountsSource,
        PipelineConfig,
        RecordingFrames,
        run_session,
    )
    from radioguide.surface import load_surface
    from radioguide.utils.atomic import write_text_atomic
    from radioguide.utils.jsonio import dumps_clean

    out = options.out
    # one camera works on a fixed surface (SfM scaled by the probe: docs/calibration.md) or a
    # depth network; a stereo surface needs the rig
    src_l, src_r, camera, rig = open_recording(
        left, right, options.calib, fps,
        need_rig=surface_dir is None and options.depth_model is None)
    marker_file = load_marker(options.marker)
    readings = read_counts_csv(counts) if counts is not None else []
    if offset_s:  # a reading stamped t counted at t - offset on the video's clock
        readings = [replace(r, time_s=r.time_s - offset_s) for r in readings]
    background_cps = options.background_cps
    if background_window is not None:
        if background_cps is not None or counts is None:
            raise DataError("--background-window needs --counts and excludes --background-cps")
        start_s, end_s = parse_window(background_window)
        background_cps = background_rate(readings, start_s, end_s)
    fixed = load_surface(surface_dir) if surface_dir is not None else None
    if fixed is None and src_r is None and options.depth_model is None:
        raise DataError("a mono recording needs --surface or --depth-model (or give --right "
                        "for stereo)")
    n = src_l.count or 0
    frame_times = np.arange(max(n, 1)) / src_l.fps
    aligned = align_to_frames(readings, frame_times)
    if readings and n and not aligned.used():
        raise DataError(f"{counts}: none of its {len(readings)} readings "
                        f"({readings[0].time_s:g}-{readings[-1].time_s:g} s) falls within the "
                        f"video (0-{frame_times[-1]:g} s)")
    config = PipelineConfig(tbr=options.tbr, camera_moves=camera_moves,
                            background_cps=background_cps,
                            surface_every=(PipelineConfig.surface_every
                                           if options.surface_every is None
                                           else options.surface_every))
    pipe, learned = build_pipeline(rig if rig is not None else camera, marker_file, options,
                                   config, src_r is not None, fixed)
    frames = RecordingFrames(src_l, src_l.fps, src_l.size, src_r, (str(left), str(right)))
    summary: dict[str, Any] = {}
    with ExitStack() as stack:
        sinks, streamer = output_sinks(stack, options, pipe, src_l.fps, src_l.size)
        with progress_bar("run", n or 1) as update:
            stats = run_session(frames, pipe, sinks, FrameCountsSource(aligned.counts,
                                                                       aligned.dwell_s),
                                progress=lambda done: update(done, max(n, done)))
        if stats.interrupted:
            summary["interrupted_at_frame"] = stats.processed
        if streamer is not None:
            summary["igtl"] = igtl_summary(streamer, options)
    written = [out / "ar.mp4", out / "frames.jsonl"]
    explored = pipe.explored_map
    if explored is not None:
        from radioguide.gamma.export import save_gamma_map

        written += save_gamma_map(explored, out)
    n_done, detected, hot = stats.processed, stats.detected, stats.hot_spots
    used = aligned.used(n_done)
    decoding = decoding_notes(left, src_l.count, n_done, stats.interrupted)
    models = options.model_summary(learned)
    summary.update({
        "frames": n_done, "frames_announced": src_l.count or None, "detected": detected,
        "readings": len(readings), "readings_used": used,
        "readings_dropped": len(readings) - used,
        "backend": models["backend"],
        "surface_source": "fixed" if fixed is not None else models["surface_source"],
        "tool_mask": (f"network {options.seg_model} ({options.backend}) + tracked probe"
                      if options.seg_model is not None else "tracked probe silhouette"),
        "hot_spots": [h.to_json() for h in hot],
        "background": {"measured_cps": background_cps, "window_s": background_window,
                       "map_cps": (pipe.gamma_map.background() if pipe.gamma_map is not None
                                   else None)},
        "notes": decoding
        + ([] if detected else ["the probe was never detected: no sensing point"])
        + ([] if readings else ["no counts given: the gamma map is empty"])
        + ([f"{len(readings) - used} of {len(readings)} readings fall outside the "
             f"{n_done} processed frames and were dropped"] if used < len(readings) else [])})
    write_text_atomic(out / "summary.json", dumps_clean(summary, indent=2) + "\n")
    if n_done:
        written.append(write_report(out, left, "radioguide run: a recording"))
    if stats.interrupted:  # one line; the notes are in summary.json
        raise interrupted(f"{out} holds the {n_done} frames before it")
    for note in summary["notes"]:
        typer.echo(f"note: {note}", err=True)
    typer.echo(f"wrote {', '.join(str(p) for p in written)} and {out / 'summary.json'} "
               f"({n_done} frames, probe detected in {detected}, {len(hot)} hot spots)")
