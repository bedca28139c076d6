"""The geometric sensing point on Jerry / Coffbee frames, to compare with the learned detectors.

Thesis ch. 3's method, frame by frame: track the marked probe in the stereo pair (dual-pattern
marker, joint stereo refinement), reconstruct the tissue from the same pair (SGBM + WLS), march
the probe's axis from the tip to the surface, and project the point into camera0. It needs the
rig's calibration and a probe that carries the marker; it gives no point where the probe is not
tracked or the axis misses the reconstructed surface. Every frame is processed on its own (the
frames of a rotation-stage dataset are not a video), so the tracker never carries a pose over.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.stereo import load_stereo_calibration
from radioguide.marker.design import MarkerDesign
from radioguide.sensing.intersect import intersect_surface
from radioguide.surface.stereo import StereoDepth
from radioguide.tracking import StereoProbeTracker
from radioguide.utils.frames import read_rgb

__all__ = ["GeometricSensing", "geometric_sensing_points"]


@dataclass(frozen=True)
class GeometricSensing:
    """The geometric method on a set of frames.

    Attributes:
        points_px: (N, 2) camera0 (x, y) per frame, NaN where no point.
        tracked: (N,) whether the probe was tracked.
        frames_per_s: Frames per second of tracking + surface + intersection.
    """

    points_px: NDArray[np.float64]
    tracked: NDArray[np.bool_]
    frames_per_s: float


def geometric_sensing_points(root: str | Path, frame_ids: Sequence[str],
                             calibration: str | Path | None = None,
                             design: MarkerDesign | None = None,
                             progress: Callable[[int, int], None] | None = None
                             ) -> GeometricSensing:
    """Track, reconstruct and intersect on each frame of a Jerry-layout folder.

    Args:
        root: The dataset (``camera0/rgb``, ``camera1/rgb``: laser-off, light on).
        frame_ids: Frames to process (e.g. the test split's).
        calibration: Rig YAML (default ``ROOT/calibration.yaml``).
        design: The probe's marker (default: the phantom's built-in design).
        progress: Called as ``progress(done, total)``.

    Raises:
        DataError: Without a calibration, or on an unreadable image.
    """
    root = Path(root)
    calib = Path(calibration) if calibration is not None else root / "calibration.yaml"
    if not calib.is_file():
        raise DataError(f"{calib}: the geometric method needs the stereo calibration")
    rig = load_stereo_calibration(calib)
    design = design or MarkerDesign.for_working_range()
    stereo = StereoDepth(rig)
    points = np.full((len(frame_ids), 2), np.nan)
    tracked = np.zeros(len(frame_ids), bool)
    seconds = 0.0
    for k, fid in enumerate(frame_ids):
        left = read_rgb(root / "camera0" / "rgb" / f"{fid}.jpg")
        right = read_rgb(root / "camera1" / "rgb" / f"{fid}.jpg")
        t0 = time.perf_counter()
        res = StereoProbeTracker(rig, design).process(left, right)
        if res.detected:
            tracked[k] = True
            surface = stereo.compute(left, right)
            hit = intersect_surface(surface, res.tip_mm, res.axis_dir, rig)
            if hit.found:
                points[k] = hit.pixel_left
        seconds += time.perf_counter() - t0
        if progress is not None:
            progress(k + 1, len(frame_ids))
    return GeometricSensing(points, tracked, len(frame_ids) / seconds if seconds > 0 else np.nan)
