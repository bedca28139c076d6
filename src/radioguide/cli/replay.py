"""The replay branch of ``radioguide run --replay SESSION_DIR``."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import Any

import typer

from radioguide.cli.common import progress_bar
from radioguide.cli.session import SessionOptions, build_pipeline, output_sinks, write_report


def _path(value: object) -> Path | None:
    return Path(str(value)) if value else None


def run_replay(folder: Path, out: Path, igtl: SessionOptions | None = None) -> None:
    """Redo a recorded live session: the same frames, times, counts, surfaces and requests.

    Writes ``ar.mp4``, ``frames.jsonl``, ``gamma_map.*`` and ``summary.json`` into ``out``.

    Args:
        folder: The live session's output folder.
        out: Where the replay writes.
        igtl: OpenIGTLink options (None: no stream).

    Raises:
        DataError: If the folder is not a complete session (naming what is missing).
    """
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.marker import load_marker
    from radioguide.runtime import (
        FrameCountsSource,
        RecordedControls,
        run_session,
    )
    from radioguide.runtime.replay import ReplayFrames, load_replay
    from radioguide.utils.atomic import write_text_atomic
    from radioguide.utils.jsonio import dumps_clean

    session = load_replay(folder)
    frames = ReplayFrames(session)
    rig = load_stereo_calibration(session.calibration, image_size=frames.size)
    marker_file = load_marker(session.marker)
    pipe_settings = session.settings.get("pipeline", {})
    models = session.settings.get("models", {})
    options = SessionOptions(
        session.calibration, session.marker, out, float(pipe_settings.get("tbr", 2.0)),
        pipe_settings.get("background_cps"), _path(models.get("depth_model")),
        _path(models.get("seg_model")), str(models.get("backend", "torch")),
        *((igtl.igtl, igtl.igtl_port, igtl.igtl_host, igtl.igtl_image_every)
          if igtl is not None else ()))
    config = replay_config(pipe_settings)
    pipe, learned = build_pipeline(rig, marker_file, options, config, session.right is not None,
                                   surface_schedule=session.surface_schedule)
    n = len(session.times_s)
    with ExitStack() as stack:
        sinks, streamer = output_sinks(stack, options, pipe, frames.fps, frames.size)
        with progress_bar("replay", n) as update:
            stats = run_session(frames, pipe, sinks,
                                FrameCountsSource(session.counts, session.dwell_s),
                                progress=lambda done: update(done, n),
                                controls=RecordedControls(session.events))
    written = [out / "ar.mp4", out / "frames.jsonl"]
    explored = pipe.explored_map
    if explored is not None:
        from radioguide.gamma.export import save_gamma_map

        written += save_gamma_map(explored, out)
    summary: dict[str, Any] = {
        "mode": "replay", "replay_of": str(folder), "frames": stats.processed,
        "detected": stats.detected, "readings_counts": int(session.counts.sum()),
        **options.model_summary(learned), "events": session.events,
        "background": {"measured_cps": pipe.config.background_cps},
        "hot_spots": [h.to_json() for h in stats.hot_spots]}
    write_text_atomic(out / "summary.json", dumps_clean(summary, indent=2) + "\n")
    if stats.processed:
        written.append(write_report(out, session.left, f"radioguide replay of {folder}"))
    typer.echo(f"wrote {', '.join(str(p) for p in written)} and {out / 'summary.json'} "
               f"(replay of {folder}: {stats.processed} frames, probe detected in "
               f"{stats.detected}, {len(stats.hot_spots)} hot spots)")


def replay_config(pipeline_settings: dict[str, Any]) -> Any:
    """The :class:`~radioguide.runtime.PipelineConfig` a session's ``session.json`` recorded.

    Sessions recorded before the stereo was matched both ways up (no ``stereo_symmetric``)
    matched it one way: replayed so, they give their own surfaces again.
    """
    from radioguide.runtime import PipelineConfig
    from radioguide.surface.stereo import StereoConfig

    background = pipeline_settings.get("background_cps")
    return PipelineConfig(
        tbr=float(pipeline_settings.get("tbr", 2.0)),
        background_cps=None if background is None else float(background),
        stereo=StereoConfig(symmetric=bool(pipeline_settings.get("stereo_symmetric", False))))
