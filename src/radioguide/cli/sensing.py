"""``radioguide sensing intersect|train|eval|predict``: where the probe senses (thesis ch. 3, 7)."""

from __future__ import annotations

from pathlib import Path

import typer

from radioguide.cli.common import OVERWRITE, check_output, handle_errors, progress_bar, read_frames
from radioguide.cli.depth import train_cmd
from radioguide.cli.surface import intersect

sensing_app = typer.Typer(no_args_is_help=True, help="The sensing area: the geometric "
                          "axis-surface intersection, and the learned detector of thesis ch. 7 "
                          "(train, evaluate, predict).")
sensing_app.command("intersect")(intersect)
sensing_app.command("train", help="Train a sensing-area network (method: sensing, data kind "
                    "jerry) or the U-Net spot baseline (method: unet, data kind jerry_spot); the "
                    "same trainer as `radioguide depth train`.")(train_cmd)


@sensing_app.command("eval")
@handle_errors
def eval_cmd(
    checkpoint: list[Path] = typer.Option(..., "--checkpoint", help="Checkpoint(s) to compare."),
    data: Path = typer.Option(..., "--data", help="Jerry / Coffbee dataset folder."),
    split: str = typer.Option("test", "--split", help="Split file: train, val, test or all."),
    calib: Path = typer.Option(None, "--calib", help="Rig YAML for the 3D error (default: "
                               "DATA/calibration.yaml when present)."),
    mean_baseline: bool = typer.Option(True, "--mean-baseline/--no-mean-baseline",
                                       help="Add the mean training label as a predictor."),
    out: Path = typer.Option(None, "--out", help="Write the table as Markdown here."),
    overwrite: bool = OVERWRITE,
) -> None:
    """2D error mean / std / median (px), R2, 3D error (mm), failure rate and frames/s."""
    import numpy as np

    from radioguide.learn.checkpoint import load_checkpoint, load_model
    from radioguide.sensing.evaluate import (
        SensingEvalRow,
        dataset_intrinsics,
        format_sensing_table,
        mean_point,
        predict_points,
        score_predictions,
    )
    from radioguide.sensing.jerry import JerryDataset
    from radioguide.sensing.spot import JerrySpotMasks, predict_spots
    from radioguide.utils.atomic import write_text_atomic

    if out is not None:
        check_output(out, folder=False, overwrite=overwrite)
    K = dataset_intrinsics(data, calib)
    rows: list[SensingEvalRow] = []
    problems: list[str] = []
    reference = None
    for ck in checkpoint:
        cfg = load_checkpoint(ck).get("train_config", {})
        size = (int(cfg.get("height", 224)), int(cfg.get("width", 224)))
        fit = str(cfg.get("data", {}).get("fit", "resize"))
        model = load_model(ck, kind="sensing")
        if model.name == "sensing":
            ds = JerryDataset(data, split, size, stereo=model.config.stereo, fit=fit)
            with progress_bar(f"evaluating {ck.name}", len(ds)) as update:
                pred, fps = predict_points(model, ds, progress=update)
            c = model.config
            label = (f"{c.backbone}+{c.points} {'stereo' if c.stereo else 'mono'}"
                     f"{' axis head' if c.head == 'axis' else ''}")
        else:  # the unet spot baseline
            spots = JerrySpotMasks(data, split, size, fit=fit)
            ds = spots.frames_dataset
            with progress_bar(f"evaluating {ck.name}", len(ds)) as update:
                pred = predict_spots(model, spots, progress=update)
            fps, label = float("nan"), "U-Net spot segmentation"
        problems = ds.problems
        reference = ds
        rows.append(SensingEvalRow(f"{label} ({ck.parent.name})",
                                   score_predictions(pred, ds, K), fps))
    if mean_baseline and reference is not None and (data / "train.txt").is_file():
        guess = mean_point(JerryDataset(data, "train", reference.size))
        rows.append(SensingEvalRow("mean training label", score_predictions(
            np.repeat(guess[None], len(reference), axis=0), reference, K)))
    text = format_sensing_table(rows, f"{data} ({split}): {len(reference or [])} frames"
                                f"{'' if K is not None else '; no intrinsics, no 3D error'}")
    if problems:
        text += f"\n\n{len(problems)} frame(s) left out:\n" + "\n".join(
            f"- {p}" for p in problems)
    typer.echo(text)
    if out is not None:
        write_text_atomic(out, text + "\n")


@sensing_app.command("predict")
@handle_errors
def predict_cmd(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="Trained sensing checkpoint."),
    images: Path = typer.Option(..., "--images", help="Laser-off image, folder or video of "
                                "the camera the model was trained on."),
    right: Path = typer.Option(None, "--right", help="The other camera (stereo models)."),
    axis: Path = typer.Option(None, "--axis", help="Folder of axis files NAME.txt (50 'row "
                              "col' lines); default: segment the probe in each frame."),
    probe_model: Path = typer.Option(None, "--probe-model", help="Probe segmenter checkpoint "
                                     "(default: the classical dark-probe mask)."),
    calib: Path = typer.Option(None, "--calib", help="Rig YAML (M1 D1 M2 D2 R T) of the "
                               "frames: the axis from the probe's silhouette and diameter "
                               "(camera M1 D1)."),
    out: Path = typer.Option(..., "--out", help="Output folder: points.txt, points.jsonl."),
    overlay: bool = typer.Option(False, "--overlay", help="Also draw axis and point: "
                                 "OUT/overlay/NAME.png."),
    overwrite: bool = OVERWRITE,
) -> None:
    """The sensing point of every frame, in the split-file format (NAME.jpg, x, y)."""
    import cv2

    from radioguide.errors import DataError
    from radioguide.sensing.axis import read_axis_file
    from radioguide.sensing.inference import SensingPredictor
    from radioguide.utils.atomic import atomic_path, write_text_atomic
    from radioguide.utils.jsonio import dumps_clean

    check_output(out, folder=True, overwrite=overwrite)
    lefts = read_frames(images)
    camera = None
    if calib is not None and lefts:
        from radioguide.geometry.stereo import load_stereo_calibration

        h, w = lefts[0][1].shape[:2]
        camera = load_stereo_calibration(calib, (w, h)).left
        if (camera.width, camera.height) != (w, h):
            raise DataError(f"{calib} is for {camera.width} x {camera.height} images, "
                            f"{images} holds {w} x {h}")
    predictor = SensingPredictor(checkpoint, probe_segmenter=probe_model, camera=camera)
    rights = read_frames(right) if right is not None else None
    if rights is not None and len(rights) != len(lefts):
        raise DataError(f"{images} has {len(lefts)} frames but {right} has {len(rights)}")
    if predictor.stereo and rights is None:
        raise DataError("this model is stereo: give --right")
    lines, records = [], []
    with progress_bar("sensing", len(lefts)) as update:
        for k, (name, rgb) in enumerate(lefts):
            axis_px = None
            if axis is not None and predictor.needs_axis:
                h, w = rgb.shape[:2]
                axis_px = read_axis_file(axis / f"{name}.txt", w, h, predictor.n_points)
            res = predictor.predict(rgb, rights[k][1] if rights is not None else None, axis_px)
            x, y = res.point_px
            lines.append(f"{name}.jpg, {x:.3f}, {y:.3f}")
            records.append(dumps_clean({"frame": name, "found": res.found,
                                        "point_px": res.point_px.tolist(),
                                        "axis_source": res.axis_source, "reason": res.reason}))
            if overlay:
                bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
                if res.axis_px is not None:
                    a, b = res.axis_px[0], res.axis_px[-1]
                    cv2.line(bgr, (round(a[0]), round(a[1])), (round(b[0]), round(b[1])),
                             (255, 255, 0), 2, cv2.LINE_AA)
                if res.found:
                    cv2.circle(bgr, (round(x), round(y)), 6, (0, 255, 0), 2, cv2.LINE_AA)
                with atomic_path(out / "overlay" / f"{name}.png") as tmp:
                    cv2.imwrite(str(tmp), bgr)
            update(k + 1, len(lefts))
    write_text_atomic(out / "points.txt", "\n".join(lines) + "\n")
    write_text_atomic(out / "points.jsonl", "\n".join(records) + "\n")
    n_found = sum('"found": true' in r for r in records)
    typer.echo(f"wrote {out / 'points.txt'}: a sensing point in {n_found} of {len(lefts)} frames")
