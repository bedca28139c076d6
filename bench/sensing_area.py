"""Learned sensing-area detection against geometry, on the phantom (issue 8; thesis Table 7.2).

Two phantom Coffbee datasets of the same camera-probe set-ups, tissue and laser labels: one
with the thesis's plain laser probe (the learned detectors' data) and its twin with the marked
probe (the geometric method's: tracking + stereo surface + axis intersection, thesis ch. 3).
Each learned configuration trains for the same CPU budget on the training set-ups and is scored
on the held-out ones beside the mean training label (the floor) and the thesis's best row.

A second table: the probe axis found in the laser-off test images by the classical dark-probe
mask and by a U-Net probe segmenter trained (same budget) on phantom probe masks of random
working poses, against the exact projected axis.

Run: ``.venv/bin/python bench/sensing_area.py [--minutes M] [--frames N] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import torch

from radioguide.learn import TrainConfig, load_model, train
from radioguide.sensing.evaluate import (
    SensingEvalRow,
    dataset_intrinsics,
    format_sensing_table,
    mean_point,
    predict_points,
    score_predictions,
)
from radioguide.sensing.geometric import geometric_sensing_points
from radioguide.sensing.jerry import JerryDataset
from radioguide.sensing.spot import JerrySpotMasks, predict_spots
from radioguide.sim.dataset import DatasetRequest, write_dataset
from radioguide.sim.scene import LaparoscopeConfig, SceneConfig

# thesis Table 7.2, ResNet50 + MLP stereo (2D: Jerry; R2 and 3D: Coffbee; 896 x 896 input)
THESIS_BEST = {"2D Mean E.": "70.5", "2D Std.": "56.8", "2D Median": "59.8", "R2 Score": "0.82",
               "3D Mean E.": "7.4", "3D Std.": "6.7", "3D Median": "4.6", "Frames/s": "50 (GPU)"}


def configurations(backbone: str) -> list[tuple[str, str, dict, bool]]:
    """(column, method, model options, stereo) of the thesis's grid, the axis head, the U-Net."""
    short = backbone.replace("resnet", "ResNet")
    grid = [(f"{short} stereo", "sensing", {"backbone": backbone, "points": "none"}, True),
            (f"{short}+MLP stereo", "sensing", {"backbone": backbone, "points": "mlp"}, True),
            (f"{short}+LSTM stereo", "sensing", {"backbone": backbone, "points": "lstm"}, True),
            (f"{short} mono", "sensing", {"backbone": backbone, "points": "none"}, False),
            (f"{short}+MLP mono", "sensing", {"backbone": backbone, "points": "mlp"}, False),
            ("ViT-tiny+MLP stereo", "sensing", {"backbone": "vit_tiny", "points": "mlp"}, True),
            (f"{short}+MLP stereo, axis head", "sensing",
             {"backbone": backbone, "points": "mlp", "head": "axis"}, True),
            ("U-Net spot seg.", "unet", {"base_channels": 16}, False)]
    return grid


def _datasets(tmp: Path, frames: int, width: int, height: int) -> tuple[Path, Path]:
    scene = replace(SceneConfig(), laparoscope=LaparoscopeConfig(width=width, height=height))
    out = []
    for probe in ("plain", "marker"):
        path = tmp / probe
        write_dataset(DatasetRequest("coffbee", frames, seed=21, scene=scene, stage_steps=2,
                                     probe=probe), path)
        out.append(path)
    gts = [[json.loads(ln)["T_cam_probe"] for ln in (p / "gt.jsonl").read_text().splitlines()]
           for p in out]
    if not np.allclose(gts[0], gts[1]) or (out[0] / "test.txt").read_text() != (
            out[1] / "test.txt").read_text():
        raise SystemExit("the plain and marked twins differ in poses or labels")
    return out[0], out[1]


def _train(out: Path, method: str, model: dict, stereo: bool, data: Path, size: int,
           minutes: float) -> Path:
    kind = "jerry" if method == "sensing" else "jerry_spot"
    cfg = TrainConfig.from_dict({
        "method": method, "model": model,
        "data": {"kind": kind, "path": str(data), "split": "train", "stereo": stereo},
        "height": size, "width": size, "batch_size": 12, "epochs": 100_000, "lr": 1e-3,
        "max_seconds": 60.0 * minutes, "out": str(out), "checkpoint_every": 100_000,
        "log_every": 20, "amp": False})
    run = train(cfg)
    print(f"  {out.name}: {run.steps} steps in {run.seconds:.0f} s, loss {run.first_loss:.4f} -> "
          f"{run.last_loss:.4f}", flush=True)
    return run.checkpoint


def _axis_table(tmp: Path, plain: Path, ids: list[str], minutes: float) -> str:
    """Off-axis error of the classical and the learned probe axis on the test frames."""
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.segmentation.inference import NetworkSegmenter
    from radioguide.sensing.axis import axis_points, dark_probe_mask
    from radioguide.sensing.silhouette import silhouette_axis
    from radioguide.sim.export import axis_annotation
    from radioguide.sim.probe import ProbeModel

    poses = tmp / "probe_masks"
    scene = replace(SceneConfig(), laparoscope=LaparoscopeConfig(width=320, height=256))
    write_dataset(DatasetRequest("tracking", 200, seed=5, scene=scene, probe="plain"), poses)
    cfg = TrainConfig.from_dict({
        "method": "unet", "model": {"base_channels": 8},
        "data": {"kind": "phantom_folder", "path": str(poses), "mask_dir": "probe_mask"},
        "height": 128, "width": 160, "batch_size": 8, "epochs": 100_000, "lr": 1e-3,
        "max_seconds": 60.0 * minutes, "out": str(tmp / "probe_unet"),
        "checkpoint_every": 100_000, "amp": False})
    run = train(cfg)
    print(f"  probe U-Net: {run.steps} steps in {run.seconds:.0f} s", flush=True)
    segmenter = NetworkSegmenter(run.checkpoint)
    rig = load_stereo_calibration(plain / "calibration.yaml")
    gt = {json.loads(ln)["id"]: json.loads(ln) for ln in
          (plain / "gt.jsonl").read_text().splitlines()}
    off: dict[str, list[float]] = {"dark-probe mask (classical)": [], "U-Net probe segmenter": [],
                                   "silhouette + diameter (calibrated)": []}
    for fid in ids:
        rgb = cv2.cvtColor(cv2.imread(str(plain / "camera0" / "rgb" / f"{fid}.jpg")),
                           cv2.COLOR_BGR2RGB)
        true = axis_annotation(np.array(gt[fid]["T_cam_probe"]), rig.left.K, rig.left.dist,
                               ProbeModel().length_mm)
        d = (true[-1] - true[0]) / np.linalg.norm(true[-1] - true[0])
        found = (axis_points(dark_probe_mask(rgb)), axis_points(segmenter.predict_mask(rgb)),
                 silhouette_axis(rgb, rig.left).points_px)
        for name, pts in zip(off, found, strict=True):
            err = np.abs((pts - true[0]) @ np.array([-d[1], d[0]]))
            off[name].append(float(np.max(err)) if np.all(np.isfinite(pts)) else np.inf)
    lines = ["| probe axis | within 2 px | median max off-axis (px) |", "|---|---|---|"]
    for name, values in off.items():
        v = np.asarray(values)
        lines.append(f"| {name} | {int((v < 2).sum())} / {len(v)} | {np.median(v):.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=1.5, help="CPU budget per network.")
    parser.add_argument("--frames", type=int, default=300, help="Frames per dataset.")
    parser.add_argument("--size", type=int, default=128, help="Network input (square), px.")
    parser.add_argument("--backbone", default="resnet18", help="ResNet of the grid.")
    parser.add_argument("--quick", action="store_true", help="0.3 min each, 120 frames.")
    args = parser.parse_args()
    minutes, frames = (0.3, 120) if args.quick else (args.minutes, args.frames)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        plain, marked = _datasets(tmp, frames, 640, 512)
        size = (args.size, args.size)
        train_set = JerryDataset(plain, "train", size)
        test = JerryDataset(plain, "test", size)
        K = dataset_intrinsics(plain)
        print(f"phantom Coffbee 640 x 512, {frames} frames (2 stage positions per set-up): "
              f"{len(train_set)} training and {len(test)} test frames with a laser label; "
              f"input {args.size} x {args.size}; {minutes:g} min of CPU per network, "
              f"{torch.get_num_threads()} threads; {time.perf_counter() - t0:.0f} s to render",
              flush=True)
        rows = []
        for name, method, model, stereo in configurations(args.backbone):
            ck = _train(tmp / name.replace(" ", "_").replace(",", ""), method, model, stereo,
                        plain, args.size, minutes)
            net = load_model(ck)
            if method == "sensing":
                ds = JerryDataset(plain, "test", size, stereo=stereo)
                pred, fps = predict_points(net, ds, batch_size=1)
            else:
                spots = JerrySpotMasks(plain, "test", size)
                ds = spots.frames_dataset
                start = time.perf_counter()
                pred = predict_spots(net, spots, batch_size=1)
                fps = len(ds) / (time.perf_counter() - start)
            rows.append(SensingEvalRow(name, score_predictions(pred, ds, K), fps))
        geo = geometric_sensing_points(marked, [f.frame_id for f in test.frames])
        rows.append(SensingEvalRow("geometric (marker + stereo)",
                                   score_predictions(geo.points_px, test, K), geo.frames_per_s))
        guess = np.repeat(mean_point(train_set)[None], len(test), axis=0)
        rows.append(SensingEvalRow("mean training label", score_predictions(guess, test, K)))
        axis_table = _axis_table(tmp, plain, [f.frame_id for f in test.frames], minutes)
    print()
    print(format_sensing_table(rows, "Held-out set-ups (2D px at 640 x 512; 3D mm)",
                               THESIS_BEST))
    print(f"\ngeometric: probe tracked in {geo.tracked.mean():.0%} of the test frames; "
          f"learned frames/s: batch 1, network only, {torch.get_num_threads()} CPU threads")
    print(f"\nProbe axis in the {len(test)} laser-off test images (640 x 512), against the exact "
          f"projected axis:\n\n{axis_table}")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
