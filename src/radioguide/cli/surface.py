"""``radioguide surface`` and ``radioguide sensing intersect``: depth, the axis-surface point."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

import numpy as np
import typer
from numpy.typing import NDArray

from radioguide.cli.common import OVERWRITE, check_output, handle_errors, progress_bar


class SurfaceMethod(StrEnum):
    """Where the surface comes from."""

    stereo = "stereo"
    sl = "sl"
    sfm = "sfm"


class SensingMethod(StrEnum):
    """How the axis meets the surface."""

    ray = "ray"
    cloud = "cloud"


def _read_frame(path: Path, frame: int) -> NDArray[np.uint8]:
    """One RGB image: an image file, or frame ``frame`` of a video or image folder."""
    from radioguide.errors import DataError
    from radioguide.utils.frames import IMAGE_SUFFIXES, FrameSource, read_rgb

    if path.is_file() and path.suffix.lower() in IMAGE_SUFFIXES:
        return read_rgb(path)
    for i, _, rgb in FrameSource(path):
        if i == frame:
            return rgb
    raise DataError(f"{path}: has no frame {frame}")


@handle_errors
def surface(
    left: Path = typer.Option(..., help="Left image, video or folder (sl: pattern folder; "
                                        "sfm: video or image folder of the sweep)."),
    right: Path | None = typer.Option(None, help="Right image/video/pattern folder (stereo, "
                                                 "sl; sfm: optional, fixes the metric scale)."),
    calib: Path = typer.Option(..., help="Calibration YAML (OpenCV FileStorage, M1 D1 ...)."),
    method: SurfaceMethod = typer.Option(SurfaceMethod.stereo, help="Surface source."),
    out: Path = typer.Option(..., help="Output folder: depth.npy, cloud.ply, preview.png."),
    frame: int = typer.Option(0, min=0, help="Frame of a video to use (stereo)."),
    projector_width: int = typer.Option(1024, min=2, help="Projector columns (sl)."),
    projector_height: int = typer.Option(768, min=2, help="Projector rows (sl)."),
    phase_period: float = typer.Option(32.0, min=2.0, help="Fringe period, projector px (sl)."),
    projector_calib: Path | None = typer.Option(
        None, "--projector-calib", help="sl: the projector's calibration (`calibrate "
                                        "projector`): camera-projector triangulation, no --right."),
    max_frames: int = typer.Option(20, min=3, help="Frames of the sweep used (sfm)."),
    marker: Path | None = typer.Option(None, help="sfm with one camera: marker.json of the "
                                                  "probe held still in the sweep (the scale)."),
    dense: bool = typer.Option(False, help="sfm: fill the depth map between the points (a "
                                           "fixed surface for `run`)."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Reconstruct the tissue surface in the left camera and write it to a folder."""
    from radioguide.errors import DataError
    from radioguide.geometry.stereo import load_stereo_calibration

    check_output(out, folder=True, overwrite=overwrite)

    if method is SurfaceMethod.stereo:
        if right is None:
            raise DataError("--method stereo needs --right")
        rgb_l, rgb_r = _read_frame(left, frame), _read_frame(right, frame)
        if rgb_l.shape != rgb_r.shape:
            raise DataError(f"{left} is {rgb_l.shape[1]}x{rgb_l.shape[0]} but {right} is "
                            f"{rgb_r.shape[1]}x{rgb_r.shape[0]}")
        from radioguide.surface import StereoDepth

        rig = load_stereo_calibration(calib, image_size=(rgb_l.shape[1], rgb_l.shape[0]))
        result = StereoDepth(rig).compute(rgb_l, rgb_r)
        result.save(out, rgb_l)
    elif method is SurfaceMethod.sl:
        from radioguide.surface.structured_light import (
            StructuredLightConfig,
            decode_projector,
            depth_from_projector,
            depth_from_stereo_codes,
            read_pattern_folder,
        )

        if right is None and projector_calib is None:
            raise DataError("--method sl needs --right (camera-camera triangulation) or "
                            "--projector-calib (camera-projector)")
        imgs_l = read_pattern_folder(left)
        size = imgs_l["white"].shape[::-1]
        if projector_calib is not None:
            from radioguide.calibration.projector import load_projector_calibration
            from radioguide.geometry.stereo import load_camera_calibration

            proj, T_cam_proj = load_projector_calibration(projector_calib)
            camera = load_camera_calibration(calib, image_size=size)
            projector_width, projector_height = proj.size
        else:
            camera = load_stereo_calibration(calib, image_size=size).left
        if camera.size != size:
            raise DataError(f"pattern images are {size[0]}x{size[1]} but the calibration is for "
                            f"{camera.width}x{camera.height}")
        cfg = StructuredLightConfig(projector_width=projector_width,
                                    projector_height=projector_height,
                                    phase_period_px=phase_period)
        codes_l = decode_projector(imgs_l, cfg)
        if projector_calib is not None:
            result = depth_from_projector(codes_l, camera, proj, T_cam_proj)
        else:
            assert right is not None
            imgs_r = read_pattern_folder(right)
            if imgs_r["white"].shape[::-1] != size:
                raise DataError("left and right pattern images differ in size")
            rig = load_stereo_calibration(calib, image_size=size)
            result = depth_from_stereo_codes(codes_l, decode_projector(imgs_r, cfg), rig)
        result.save(out, np.repeat(imgs_l["white"][..., None], 3, axis=2))
    else:
        from radioguide.geometry.stereo import (
            StereoRig,
            is_stereo_calibration,
            load_camera_calibration,
        )
        from radioguide.surface.sfm import (
            SfmConfig,
            densified,
            reconstruct_sweep,
            without_probe,
        )
        from radioguide.utils.frames import FrameSource

        src = FrameSource(left)
        cameras = (load_stereo_calibration(calib, image_size=src.size)
                   if right is not None or is_stereo_calibration(calib)
                   else load_camera_calibration(calib, image_size=src.size))
        step = max(1, (src.count or max_frames) // max_frames)
        lefts = [rgb for i, _, rgb in src if i % step == 0][:max_frames]
        rights = probe_poses = None
        if right is not None:
            rights = [rgb for i, _, rgb in FrameSource(right) if i % step == 0][:max_frames]
        elif marker is not None:  # one camera: the still probe gives the scale
            from radioguide.marker import load_marker
            from radioguide.tracking import ProbeTracker

            marker_file = load_marker(marker)
            cam = cameras.left if isinstance(cameras, StereoRig) else cameras
            probe_poses = []
            for rgb in lefts:
                res_t = ProbeTracker(cam, marker_file.design).process(rgb)
                probe_poses.append(res_t.in_probe_frame(marker_file.T_marker_probe).T_cam_probe)
        with progress_bar("sfm", 1) as update:
            res = reconstruct_sweep(lefts, cameras, rights, SfmConfig(), probe_poses=probe_poses)
            update(1, 1)
        if probe_poses is not None:  # the still probe is no tissue
            ref = min(res.T_cam_world)
            if np.all(np.isfinite(probe_poses[ref])):
                res = without_probe(res, probe_poses[ref])
        result = densified(res.surface) if dense else res.surface
        result.save(out, cloud=(res.points_mm, res.colours))
        typer.echo(f"registered {res.n_registered} of {res.n_images} images, "
                   f"scale {res.scale_mm_per_unit:.4g} mm per unit ({res.scale_source})")
    typer.echo(f"wrote {out} (coverage {result.coverage:.0%})")


@handle_errors
def intersect(
    poses: Path = typer.Option(..., help="poses.jsonl from `radioguide track`."),
    surface_dir: Path = typer.Option(..., "--surface", help="Folder from `radioguide surface`."),
    out: Path = typer.Option(..., help="Output JSON-lines file, one line per pose."),
    calib: Path | None = typer.Option(None, help="Calibration YAML (adds the right pixel)."),
    method: SensingMethod = typer.Option(SensingMethod.ray, help="Ray march or point cloud."),
    fwhm_deg: float = typer.Option(40.0, min=1.0, max=170.0,
                                   help="Collimator FWHM for the footprint, degrees."),
    max_distance: float = typer.Option(150.0, min=1.0, help="Farthest tip distance, mm."),
    radius: float = typer.Option(1.0, min=0.05, help="Point-cloud method: points within this "
                                                     "distance of the axis count, mm (2-3 for "
                                                     "a sparse SfM cloud)."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Find where the probe axis meets the tissue for every tracked pose."""
    import json

    from radioguide.errors import DataError
    from radioguide.geometry.stereo import (
        is_stereo_calibration,
        load_camera_calibration,
        load_stereo_calibration,
    )
    from radioguide.sensing import collimator_footprint, intersect_point_cloud, intersect_surface
    from radioguide.surface import load_surface
    from radioguide.utils.atomic import atomic_path
    from radioguide.utils.jsonio import dumps_clean

    check_output(out, folder=False, overwrite=overwrite)
    surf = load_surface(surface_dir)
    rig = None
    if calib and is_stereo_calibration(calib):
        rig = load_stereo_calibration(calib, image_size=surf.camera.size)
    elif calib:  # checked, though one camera adds nothing to the surface's own (no right pixel)
        load_camera_calibration(calib, image_size=surf.camera.size)
    cloud = surf.points() if method is SensingMethod.cloud else None
    try:
        lines = [ln for ln in poses.read_text(encoding="utf-8").splitlines() if ln.strip()]
    except OSError as exc:
        raise DataError(f"{poses}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise DataError(f"{poses}: not a text (JSON lines) file") from None
    if not lines:
        raise DataError(f"{poses}: no pose records (one JSON line per frame)")
    records = []
    for k, line in enumerate(lines):
        try:
            rec = json.loads(line)
            T = np.array(rec["T_cam_probe"], dtype=np.float64)
            records.append((rec.get("frame", k), rec.get("time_s"), bool(rec["detected"]), T))
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise DataError(f"{poses}: line {k + 1} is not a pose record ({exc})") from None
        if T.shape != (4, 4):
            raise DataError(f"{poses}: line {k + 1}: T_cam_probe must be 4x4, got shape "
                            f"{T.shape}")
    n_found = 0
    with atomic_path(out) as tmp, open(tmp, "w", encoding="utf-8") as fh, \
            progress_bar("sensing", len(lines)) as update:
        for k, (frame, time_s, detected, T) in enumerate(records):
            tip, axis = T[:3, 3], T[:3, 2]
            if not detected or not np.all(np.isfinite(T)):
                res = None
            elif cloud is not None:
                res = intersect_point_cloud(cloud, tip, axis, radius_mm=radius, rig=rig,
                                            surface=surf)
            else:
                res = intersect_surface(surf, tip, axis, rig, max_distance_mm=max_distance)
            row: dict[str, object] = {"frame": frame, "time_s": time_s}
            if res is None:
                row.update({"found": False, "reason": "probe not detected"})
            else:
                row.update(res.to_json())
                n_found += res.found
                fp = collimator_footprint(surf, tip, axis, fwhm_deg) if res.found else None
                row["footprint"] = None if fp is None else {
                    "ellipse_px": {"centre": fp.ellipse[0], "axes": fp.ellipse[1],
                                   "angle_deg": fp.ellipse[2]},
                    "area_mm2": fp.area_mm2, "fwhm_deg": fp.fwhm_deg}
            fh.write(dumps_clean(row) + "\n")
            update(k + 1, len(lines))
    typer.echo(f"wrote {out}: sensing point found in {n_found} of {len(lines)} poses")
