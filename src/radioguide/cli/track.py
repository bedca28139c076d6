"""``radioguide track``: track the probe in a video or image folder."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path

import typer

from radioguide.cli.common import (
    OVERWRITE,
    check_output,
    decoding_notes,
    handle_errors,
    open_recording,
    progress_bar,
)


@handle_errors
def track(
    left: Path = typer.Option(..., help="Left (or only) video file or image folder."),
    right: Path | None = typer.Option(None, help="Right video or folder: stereo refinement."),
    calib: Path = typer.Option(..., help="Calibration YAML (OpenCV FileStorage: M1 D1 M2 D2 R "
                                         "T, or M1 D1 alone for one camera)."),
    marker: Path = typer.Option(..., help="marker.json of the probe's marker."),
    out: Path = typer.Option(..., help="Output JSON-lines file, one line per frame."),
    overlay: Path | None = typer.Option(None, help="Also write an annotated mp4 video."),
    fps: float = typer.Option(25.0, help="Frame rate of an image folder."),
    no_flow: bool = typer.Option(False, help="Disable the optical-flow fallback."),
    smooth: bool = typer.Option(False, help="One-Euro temporal smoothing of the pose."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Track the probe (6-DoF pose) in every frame; one JSON line per frame."""
    import numpy as np

    from radioguide.marker import load_marker
    from radioguide.runtime import RecordingFrames
    from radioguide.tracking import OneEuroPoseFilter, ProbeTracker, StereoProbeTracker
    from radioguide.tracking.overlay import draw_tracking
    from radioguide.utils.atomic import atomic_text_file
    from radioguide.utils.jsonio import dumps_clean
    from radioguide.utils.video import Mp4Writer

    for path in (out, overlay):
        if path is not None:
            check_output(path, folder=False, overwrite=overwrite)
    source, right_source, camera, rig = open_recording(left, right, calib, fps)
    marker_file = load_marker(marker)
    design = marker_file.design
    T_marker_probe = marker_file.T_marker_probe  # the identity unless calibrated
    if right_source is not None:
        assert rig is not None
        stereo = StereoProbeTracker(rig, design, use_optical_flow=not no_flow)
    tracker = ProbeTracker(camera, design, use_optical_flow=not no_flow)
    smoother = OneEuroPoseFilter() if smooth else None
    frames = RecordingFrames(source, source.fps, source.size, right_source,
                             (str(left), str(right)))
    with ExitStack() as stack:
        fh = stack.enter_context(atomic_text_file(out))
        writer = None
        if overlay is not None:
            writer = stack.enter_context(Mp4Writer(overlay, source.fps, source.size))
        with progress_bar("track", source.count or 1) as update:
            for frame in frames:  # DataError when one stream ends before the other
                i, t, rgb = frame.index, frame.time_s, frame.left
                res = (stereo.process(rgb, frame.right) if frame.right is not None
                       else tracker.process(rgb)).in_probe_frame(T_marker_probe)
                if smoother is not None:
                    res.T_cam_probe = smoother(res.T_cam_probe, t)
                tip_px = camera.project(res.tip_mm) if res.detected else np.full(2, np.nan)
                fh.write(dumps_clean({
                    "frame": i, "time_s": t, "detected": res.detected,
                    "tracked_by": res.tracked_by, "T_cam_probe": res.T_cam_probe,
                    "tip_mm": res.tip_mm, "axis_dir": res.axis_dir, "tip_px": tip_px,
                    "reproj_err_px": res.reproj_err_px, "pattern": res.pattern,
                    "n_features": res.n_features, "quality": res.quality}) + "\n")
                if writer is not None:
                    writer.write(draw_tracking(rgb, camera, res))
                update(i + 1, max(source.count, i + 1))
    for note in decoding_notes(left, source.count, source.decoded):
        typer.echo(f"note: {note}", err=True)
    typer.echo(f"wrote {out}" + (f" and {overlay}" if overlay else "")
               + f" ({source.decoded} frames)")
