"""Export a native phantom dataset in the Jerry/Coffbee layout of thesis chapter 7.

Layout written (``docs/datasets.md``), with ``camera0`` the left camera, the one the labels
belong to, and ``camera1`` the right::

    camera{0,1}/rgb/ID.jpg          laparoscope light on, laser off
    camera{0,1}/laser_on/ID.jpg     light off, laser on
    camera{0,1}/laser_off/ID.jpg    light off, laser off
    laserptGT/CenterPt.txt          "ID.jpg, x, y" laser centre in camera0 (exact), per frame
    laserptGT/CenterPt_camera1.txt  the same in camera1
    line_annotation_sample/ID.txt   50 probe-axis pixels "row col", unordered, as released
    depthGT/ID.npy                  camera0 depth, float32 mm (Coffbee only)
    train.txt, val.txt, test.txt    "ID.jpg, x, y", split by camera-probe set-up

``camera0/line_annotation_sample`` and ``camera0/depthGT`` hold the same files (hard links),
where the public loaders look for them. Frames whose laser point is hidden or outside camera0
are left out of the split files.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from radioguide.errors import DataError
from radioguide.geometry.se3 import apply_transform
from radioguide.geometry.stereo import load_stereo_calibration
from radioguide.sim.probe import ProbeModel
from radioguide.utils.atomic import link_or_copy, write_jpeg_atomic, write_text_atomic

__all__ = ["AXIS_POINTS", "axis_annotation", "export_jerry"]

AXIS_POINTS = 50
_SPLIT = (0.7, 0.15, 0.15)


def axis_annotation(T_cam_probe: np.ndarray, K: np.ndarray, dist: np.ndarray,
                    length_mm: float, n: int = AXIS_POINTS) -> np.ndarray:
    """Pixels of ``n`` points evenly spaced on the probe axis, back of the probe to the tip.

    Args:
        T_cam_probe: (4, 4) probe pose in the camera frame.
        K: (3, 3) camera intrinsics.
        dist: Distortion coefficients.
        length_mm: Probe length, mm.
        n: Number of points.

    Returns:
        (n, 2) pixel coordinates (x, y), ordered from the back of the probe to the tip.
    """
    z = np.linspace(-length_mm, 0.0, n)
    pts = apply_transform(T_cam_probe, np.column_stack([np.zeros(n), np.zeros(n), z]))
    img, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, dist)
    return img.reshape(-1, 2)


def export_jerry(native: str | Path, out: str | Path | None = None, with_depth: bool = True,
                 setup_size: int = 10, seed: int = 0) -> Path:
    """Write the Jerry (``with_depth=False``) or Coffbee layout of a native dataset.

    Args:
        native: A complete native dataset folder (with ``gt.jsonl``).
        out: Destination (default: the native folder itself).
        with_depth: Write ``depthGT`` (Coffbee); Jerry has no depth.
        setup_size: Frames per camera-probe set-up (10 stage positions), kept in one split.
        seed: Seed of the set-up shuffle for the split.

    Returns:
        The destination folder.
    """
    native = Path(native)
    out = Path(out) if out is not None else native
    gt_path = native / "gt.jsonl"
    if not gt_path.is_file():
        raise DataError(f"{native}: no gt.jsonl (is the dataset complete?)")
    frames = [json.loads(line) for line in gt_path.read_text().splitlines() if line.strip()]
    rig = load_stereo_calibration(native / "calibration.yaml")
    length = ProbeModel().length_mm
    rng = np.random.default_rng(seed)
    centre: dict[str, list[str]] = {"left": [], "right": []}
    labelled: dict[int, str] = {}
    for fr in frames:
        fid = fr["id"]
        for cam_idx, view in ((0, "left"), (1, "right")):
            cam_dir = out / f"camera{cam_idx}"
            write_jpeg_atomic(native / view / "rgb" / f"{fid}.png", cam_dir / "rgb" / f"{fid}.jpg")
            for kind in ("laser_on", "laser_off"):
                src = native / view / kind / f"{fid}.png"
                if src.is_file():
                    write_jpeg_atomic(src, cam_dir / kind / f"{fid}.jpg")
            px = fr["intersection_px"][view]
            if px is not None and px[0] is not None:
                line = f"{fid}.jpg, {px[0]:.3f}, {px[1]:.3f}"
                centre[view].append(line)
                if cam_idx == 0:
                    labelled[fr["frame"]] = line
        T = np.asarray(fr["T_cam_probe"], dtype=np.float64)
        axis_px = axis_annotation(T, rig.left.K, rig.left.dist, length)
        order = rng.permutation(len(axis_px))
        rows = [f"{round(axis_px[k, 1])} {round(axis_px[k, 0])}" for k in order]
        ann = out / "camera0" / "line_annotation_sample" / f"{fid}.txt"
        write_text_atomic(ann, "\n".join(rows) + "\n")
        link_or_copy(ann, out / "line_annotation_sample" / f"{fid}.txt")
        if with_depth:
            src = native / "left" / "depth" / f"{fid}.npy"
            link_or_copy(src, out / "camera0" / "depthGT" / f"{fid}.npy")
            link_or_copy(src, out / "depthGT" / f"{fid}.npy")
    write_text_atomic(out / "laserptGT" / "CenterPt.txt", "\n".join(centre["left"]) + "\n")
    write_text_atomic(out / "laserptGT" / "CenterPt_camera1.txt",
                      "\n".join(centre["right"]) + "\n")
    setups = sorted({fr["frame"] // setup_size for fr in frames})
    setups = [setups[k] for k in rng.permutation(len(setups))]
    n_train = max(1, round(_SPLIT[0] * len(setups)))
    n_val = round(_SPLIT[1] * len(setups))
    groups = {"train": setups[:n_train], "val": setups[n_train:n_train + n_val],
              "test": setups[n_train + n_val:]}
    for name, members in groups.items():
        keep = set(members)
        lines = [labelled[f] for f in sorted(labelled) if f // setup_size in keep]
        write_text_atomic(out / f"{name}.txt", "\n".join(lines) + ("\n" if lines else ""))
    return out
