"""Depth ground truth of an acquisition: each pose's structured-light stack, triangulated.

The Coffbee layout's ``depthGT/ID.npy`` (camera0's depth, float32 mm, 0 where unknown; also
under ``camera0/depthGT``) from the captures ``left|right/sl/ID/``, the Gray-code and
phase-shift stacks decoded (:func:`~radioguide.surface.structured_light.decode_projector`,
thesis ch. 5). With the projector's calibration (``projector.yaml``, ``calibrate projector``)
camera0's pixels are triangulated against the projector's columns
(:func:`~radioguide.surface.structured_light.depth_from_projector`): its baseline, some 30 mm,
is six times the laparoscope's, and the phantom's depth comes out about six times finer.
Without it the two cameras are triangulated through the pixels the same projector point lights
(:func:`~radioguide.surface.structured_light.depth_from_stereo_codes`): no projector
calibration, the rig's ``calibration.yaml`` alone. Poses whose depth map exists are skipped,
so an interrupted build resumes.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from radioguide.geometry.stereo import load_stereo_calibration
from radioguide.surface.stereo import RectifiedGrid
from radioguide.surface.structured_light import (
    StructuredLightConfig,
    decode_projector,
    depth_from_projector,
    depth_from_stereo_codes,
    read_pattern_folder,
)
from radioguide.utils.atomic import atomic_path, link_or_copy

__all__ = ["MIN_COVERAGE", "build_depth_gt"]

MIN_COVERAGE = 0.05  # a depth map covering less of the image is reported


def build_depth_gt(out: Path, config: StructuredLightConfig) -> tuple[int, list[str]]:
    """Write ``depthGT/ID.npy`` for every captured pose with a structured-light stack.

    Args:
        out: The acquisition folder (``captures/``, ``left|right/sl/``, ``calibration.yaml``).
        config: The projector's resolution and fringe period, for the decoder.

    Returns:
        The number of depth maps there now, and problems (one line each).
    """
    calib = out / "calibration.yaml"
    if not calib.is_file():
        return 0, ["no depthGT: the dataset has no calibration.yaml"]
    rig = load_stereo_calibration(calib)
    projector = None
    if (out / "projector.yaml").is_file():
        from radioguide.calibration.projector import load_projector_calibration

        projector = load_projector_calibration(out / "projector.yaml")
        config = replace(config, projector_width=projector[0].width,
                         projector_height=projector[0].height)
    grid: RectifiedGrid | None = None
    done, problems = 0, []
    for record in sorted(out.glob("captures/*.json")):
        fid = record.stem
        target = out / "depthGT" / f"{fid}.npy"
        if not target.is_file():
            stacks = [out / side / "sl" / fid for side in ("left", "right")]
            if not stacks[0].is_dir() or (projector is None and not stacks[1].is_dir()):
                continue
            left = decode_projector(read_pattern_folder(stacks[0]), config)
            if projector is not None:
                surface = depth_from_projector(left, rig.left, *projector)
            else:
                grid = grid or RectifiedGrid(rig)
                right = decode_projector(read_pattern_folder(stacks[1]), config)
                surface = depth_from_stereo_codes(left, right, rig, grid)
            if surface.coverage < MIN_COVERAGE:
                problems.append(f"{fid}: structured light gave depth on only "
                                f"{surface.coverage:.1%} of the image")
            with atomic_path(target) as tmp, tmp.open("wb") as fh:
                np.save(fh, surface.depth)
        link_or_copy(target, out / "camera0" / "depthGT" / f"{fid}.npy")
        done += 1
    return done, problems
