"""``radioguide calibrate board`` and ``radioguide calibrate camera``."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from radioguide.cli.common import OVERWRITE, check_output, handle_errors, progress_bar

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from radioguide.calibration.board import CalibrationBoard
    from radioguide.utils.frames import FrameSource

KIND_HELP = "chessboard or charuco."
INNER_HELP = "Inner corners COLSxROWS (not squares), e.g. 9x6."
MARKER_MM = typer.Option(None, "--marker-mm", help="ChArUco marker side, mm (0.7 of a square).")
DICTIONARY = typer.Option("5x5", help="ChArUco dictionary: 4x4, 5x5 or 6x6.")


def _board(kind: str, inner: str, square_mm: float, marker_mm: float | None,
           dictionary: str) -> CalibrationBoard:
    from radioguide.calibration.board import CalibrationBoard, parse_inner

    return CalibrationBoard(kind, parse_inner(inner), square_mm, marker_mm,  # type: ignore[arg-type]
                            dictionary)


@handle_errors
def board(
    kind: str = typer.Option("charuco", "--kind", help=KIND_HELP),
    inner: str = typer.Option("9x6", help=INNER_HELP),
    square_mm: float = typer.Option(12.0, "--square-mm", help="Square side, mm."),
    marker_mm: float | None = MARKER_MM,
    dictionary: str = DICTIONARY,
    dpi: float = typer.Option(600.0, min=50.0, help="Resolution of the PNG."),
    out: Path = typer.Option(..., help="Output folder."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Print a calibration board at scale: board.svg (mm), board.png (DPI) and board.json.

    Both prints carry a 10 mm scale bar: measure it, and a square, on the paper.
    """
    from radioguide.marker.files import MM_PER_INCH
    from radioguide.utils.atomic import write_png_atomic, write_text_atomic
    from radioguide.utils.jsonio import write_json_atomic

    spec = _board(kind, inner, square_mm, marker_mm, dictionary)
    check_output(out, folder=True, overwrite=overwrite)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "board.svg", spec.svg())
    write_png_atomic(out / "board.png", spec.print_image(dpi / MM_PER_INCH), dpi)
    write_json_atomic(out / "board.json", {
        "kind": spec.kind, "inner": list(spec.inner), "square_mm": spec.square_mm,
        "marker_mm": spec.marker_mm, "dictionary": spec.dictionary})
    typer.echo(f"wrote {out / 'board.svg'}, {out / 'board.png'} and {out / 'board.json'} "
               f"({spec.describe()}); print at 100 %, then measure a square and give that to "
               "--square-mm")


def _names(src: FrameSource) -> list[str]:
    from radioguide.utils.frames import IMAGE_SUFFIXES

    if src.path.is_dir():
        return sorted(p.stem for p in src.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    return [f"frame {i}" for i in range(src.count)]


def _grey_frames(src: FrameSource, step: int) -> Iterator[tuple[int, NDArray[np.uint8]]]:
    import cv2

    for i, _, rgb in src:
        if i % step == 0:
            yield i, cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


@handle_errors
def camera(
    left: Path = typer.Option(..., help="Left (or only) camera: a video or an image folder."),
    right: Path | None = typer.Option(None, help="Right camera (stereo), the same views: "
                                                 "paired by order, or by name in folders."),
    board_kind: str = typer.Option("chessboard", "--board", help=KIND_HELP),
    inner: str = typer.Option(..., help=INNER_HELP),
    square_mm: float = typer.Option(..., "--square-mm", help="Measured square side, mm."),
    marker_mm: float | None = MARKER_MM,
    dictionary: str = DICTIONARY,
    step: int = typer.Option(0, min=0, help="Use every STEP-th frame (0: all images of a "
                                            "folder, ~100 frames of a video)."),
    max_blur: float = typer.Option(1.5, "--max-blur-px", min=0.1,
                                   help="Reject views whose edges are blurred more, px."),
    out: Path = typer.Option(..., help="Output folder: calibration.yaml, report.html."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Calibrate one camera or a stereo pair from views of a board.

    Film the board (flat, well lit) from 15-30 poses: tilted up to 45 degrees in different
    directions, near every part of the image, the whole board in view for a chessboard.
    Blurred, partial and repeated views are rejected, the rest calibrated (OpenCV), and
    calibration.yaml (SCARED keys M1 D1 [M2 D2 R T], image size, RMS) written with report.html.
    """
    from radioguide.calibration.report import assess, write_calibration_report
    from radioguide.calibration.solve import calibrate_mono, calibrate_stereo
    from radioguide.calibration.views import ScreenSettings, mark_duplicates, screen_views
    from radioguide.errors import CalibrationError, DataError
    from radioguide.geometry.stereo import save_camera_calibration, save_stereo_calibration
    from radioguide.utils.frames import FrameSource

    spec = _board(board_kind, inner, square_mm, marker_mm, dictionary)
    check_output(out, folder=True, overwrite=overwrite)
    src_l = FrameSource(left)
    src_r = FrameSource(right) if right is not None else None
    names_l = _names(src_l)
    pick: list[int] | None = None
    pick_r: set[int] | None = None
    if src_r is not None:
        if src_r.size != src_l.size:
            raise DataError(f"left views are {src_l.size[0]}x{src_l.size[1]}, right views "
                            f"{src_r.size[0]}x{src_r.size[1]}")
        names_r = _names(src_r)
        shared = sorted(set(names_l) & set(names_r))
        if src_l.path.is_dir() and src_r.path.is_dir() and shared and names_l != names_r:
            pick = [names_l.index(n) for n in shared]  # pairs by name
            pick_r = {names_r.index(n) for n in shared}
        elif src_l.count_is_exact and src_r.count_is_exact and src_l.count != src_r.count:
            raise DataError(f"{src_l.count} left views but {src_r.count} right views, and no "
                            "shared file names to pair them by")
    step = step or (1 if src_l.count_is_exact else max(1, src_l.count // 100))
    settings = ScreenSettings(max_blur_px=max_blur)
    total = src_l.count + (src_r.count if src_r is not None else 0)
    with progress_bar("detect", total or 1) as update:
        done = [0]

        def frames(src: FrameSource, names: list[str], keep: set[int] | None
                   ) -> Iterator[tuple[str, NDArray[np.uint8]]]:
            for i, grey in _grey_frames(src, step):
                done[0] += step
                update(min(done[0], total), total)
                if keep is None or i in keep:
                    yield (names[i] if i < len(names) else f"frame {i}"), grey

        # a stereo view repeats another only where both cameras' views do: judged on the pairs
        views_l = screen_views(spec, frames(src_l, names_l, None if pick is None else set(pick)),
                               settings, repeats=src_r is None)
        views_r = None
        if src_r is not None:
            views_r = screen_views(spec, frames(src_r, _names(src_r), pick_r), settings,
                                   repeats=False)
    if not any(v.detection is not None for v in views_l + (views_r or [])):
        raise CalibrationError(f"the {spec.describe()} was found in none of the "
                               f"{len(views_l)} views: check --board and --inner (inner "
                               "corners, not squares)")
    size = src_l.size
    if views_r is None:
        mono = calibrate_mono(spec, views_l, size)
        out.mkdir(parents=True, exist_ok=True)
        save_camera_calibration(mono.camera, out / "calibration.yaml",
                                extra={"rms_px": mono.rms_px, "views_used": mono.n_used})
        write_calibration_report(out / "report.html", spec.describe(), [mono])
        cals, stereo = [mono], None
    else:
        assert src_r is not None
        if len(views_r) != len(views_l):
            raise DataError(f"{len(views_l)} left views but {len(views_r)} right views")
        mark_duplicates(views_l, settings.duplicate_px, partners=views_r)
        stereo = calibrate_stereo(spec, views_l, views_r, size)
        out.mkdir(parents=True, exist_ok=True)
        save_stereo_calibration(stereo.rig, out / "calibration.yaml", extra={
            "rms_px": stereo.rms_px, "rms_left_px": stereo.left.rms_px,
            "rms_right_px": stereo.right.rms_px, "pairs_used": len(stereo.pairs)})
        write_calibration_report(out / "report.html", spec.describe(),
                                 [stereo.left, stereo.right], stereo,
                                 _pair(src_l, src_r, stereo.pairs[0]))
        cals = [stereo.left, stereo.right]
    verdict = assess(cals, stereo)
    rms = stereo.rms_px if stereo is not None else cals[0].rms_px
    typer.echo(f"wrote {out / 'calibration.yaml'} and {out / 'report.html'}: "
               f"{cals[0].n_used} of {len(views_l)} views used, RMS {rms:.3f} px"
               + (f", baseline {stereo.rig.baseline_mm:.2f} mm" if stereo is not None else "")
               + f"; {verdict[0]}")
    for line in verdict[1:]:
        typer.echo(f"note: {line}", err=True)


def _pair(src_l: FrameSource, src_r: FrameSource, name: str
          ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """The images of the named left view and its right partner (read again)."""
    names_l = _names(src_l)
    index = names_l.index(name) if name in names_l else int(name.split()[-1])
    names_r = _names(src_r)
    right_index = names_r.index(name) if (src_l.path.is_dir() and src_r.path.is_dir()
                                          and name in names_r) else index
    images = []
    for src, k in ((src_l, index), (src_r, right_index)):
        images.append(next(rgb for i, _, rgb in src if i == k))
    return images[0], images[1]


@handle_errors
def probe(
    left: Path = typer.Option(..., help="The pivot recording: a video or an image folder."),
    calib: Path = typer.Option(..., help="The camera's calibration (one camera or stereo)."),
    marker: Path = typer.Option(..., help="marker.json of the marker on the probe."),
    out: Path = typer.Option(..., help="Folder of the calibrated marker (marker.json and its "
                                       "textures); --marker is left unchanged."),
    fps: float = typer.Option(25.0, help="Frame rate of an image folder."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Find the probe's tip and axis in its marker's frame (a hand-wrapped strip sits off).

    Film the probe with its tip held in a divot (a small dent in something rigid), the camera
    still, while the probe is rocked 20-30 degrees about the tip in every direction and turned
    about its axis, 10-20 s. The tip comes from a pivot calibration, the axis from the probe's
    outline in the frames. Give the new marker.json to track and run.
    """
    import cv2
    import numpy as np

    from radioguide.calibration.probe import calibrate_probe
    from radioguide.cli.common import open_recording
    from radioguide.marker import load_marker, write_probe_calibration
    from radioguide.tracking import ProbeTracker

    check_output(out, folder=True, overwrite=overwrite)
    source, _, camera, _ = open_recording(left, None, calib, fps)
    marker_file = load_marker(marker)
    design = marker_file.design
    tracker = ProbeTracker(camera, design)
    poses, images = [], []
    with progress_bar("track", source.count or 1) as update:
        for i, _, rgb in source:
            res = tracker.process(rgb)  # poses carried by optical flow alone are not used
            poses.append(res.T_cam_probe if res.tracked_by == "detection"
                         else np.full((4, 4), np.nan))
            images.append(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
            update(i + 1, max(source.count, i + 1))
    result = calibrate_probe(poses, images, camera, design.radius_mm, design.body_length_mm)
    path = write_probe_calibration(marker, out, result.T_marker_probe, result.details())
    d = result.details()
    tip = result.pivot.tip_marker_mm
    typer.echo(f"wrote {path}: tip at ({tip[0]:.2f}, {tip[1]:.2f}, {tip[2]:.2f}) mm in the "
               f"marker's frame (pivot RMS {result.pivot.rms_mm:.2f} mm over "
               f"{d['pivot_poses']} of {result.frames} frames, rocked "
               f"{result.pivot.spread_deg:.0f} degrees), axis tilted "
               f"{d['axis_tilt_deg']:.2f} degrees from the marker's (RMS "
               f"{result.axis_misfit_deg:.2f} degrees over {result.axis_planes} outline edges)")


@handle_errors
def projector(
    captures: Path = typer.Option(..., help="Folder of board poses: one sub-folder each, with "
                                            "the pattern stack (gray_col_00.png, ..., "
                                            "white.png, black.png, phase_0.png, ...)."),
    calib: Path = typer.Option(..., help="The camera's calibration (its left camera is used)."),
    board_kind: str = typer.Option("chessboard", "--board", help=KIND_HELP),
    inner: str = typer.Option(..., help=INNER_HELP),
    square_mm: float = typer.Option(..., "--square-mm", help="Measured square side, mm."),
    marker_mm: float | None = MARKER_MM,
    projector_size: str = typer.Option("1024x768", help="Projector resolution WxH."),
    phase_period: float = typer.Option(32.0, min=2.0, help="Fringe period, projector px."),
    out: Path = typer.Option(..., help="The projector file to write (YAML)."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Calibrate a structured-light projector beside a calibrated camera.

    Project the pattern stack on a flat board at 6-15 poses (tilted, spread over the projected
    field) and save each pose's captures in its own folder. The board's corners are carried
    into the projector by local homographies of the decoded pixels (Moreno and Taubin 2012).
    """
    from radioguide.calibration.board import parse_inner
    from radioguide.calibration.projector import calibrate_projector, save_projector_calibration
    from radioguide.errors import DataError
    from radioguide.geometry.stereo import load_camera_calibration
    from radioguide.surface.structured_light import (
        StructuredLightConfig,
        decode_projector,
        read_pattern_folder,
    )

    check_output(out, folder=False, overwrite=overwrite)
    spec = _board(board_kind, inner, square_mm, marker_mm, "5x5")
    size = parse_inner(projector_size)
    if not captures.is_dir():
        raise DataError(f"{captures}: not a folder of board poses")
    poses = sorted(p for p in captures.iterdir() if p.is_dir())
    if not poses:
        raise DataError(f"{captures}: no pose folders in it")
    cfg = StructuredLightConfig(projector_width=size[0], projector_height=size[1],
                                phase_period_px=phase_period)
    first = read_pattern_folder(poses[0])  # its size, for a calibration file without one
    camera = load_camera_calibration(calib, image_size=first["white"].shape[::-1])
    views = []
    with progress_bar("decode", len(poses)) as update:
        for k, folder in enumerate(poses):
            images = first if k == 0 else read_pattern_folder(folder)
            white = images["white"]
            if white.shape[::-1] != camera.size:
                raise DataError(f"{folder}: images are {white.shape[1]}x{white.shape[0]} but "
                                f"the calibration is for {camera.width}x{camera.height}")
            det = spec.detect(white)
            if det is not None:
                views.append((det, decode_projector(images, cfg)))
            update(k + 1, len(poses))
    cal = calibrate_projector(spec, views, camera, size)
    save_projector_calibration(cal, out)
    t = cal.T_cam_projector[:3, 3]
    typer.echo(f"wrote {out}: {cal.views} of {len(poses)} poses used, RMS {cal.rms_px:.3f} px, "
               f"projector focal {cal.projector.K[0, 0]:.1f} px, at ({t[0]:.1f}, {t[1]:.1f}, "
               f"{t[2]:.1f}) mm from the camera")
