"""``radioguide seg train|eval|predict|export``: tool segmentation (SDSNet, U-Net)."""

from __future__ import annotations

from pathlib import Path

import typer

from radioguide.cli.common import OVERWRITE, check_output, handle_errors, progress_bar, read_frames
from radioguide.cli.depth import train_cmd

seg_app = typer.Typer(no_args_is_help=True, help="Tool segmentation (SDSNet, U-Net): train, "
                      "evaluate, predict masks, export to ONNX.")
seg_app.command("train", help="Train SDSNet or the U-Net (method: sdsnet | unet in the config; "
                "the same trainer as `radioguide depth train`).")(train_cmd)


@seg_app.command("eval")
@handle_errors
def eval_cmd(
    checkpoint: list[Path] = typer.Option(..., "--checkpoint", help="Checkpoint(s) to compare."),
    config: Path = typer.Option(..., "--config", help="YAML whose 'data' section is the test "
                                "set, with true masks (a training config works)."),
    out: Path = typer.Option(None, "--out", help="Write the table as Markdown here."),
    overwrite: bool = OVERWRITE,
) -> None:
    """IoU and Dice (per image, averaged) and the depth branch's SSIM."""
    from radioguide.learn.checkpoint import load_model
    from radioguide.learn.config import build_dataset, load_train_config
    from radioguide.segmentation.evaluate import evaluate_segmentation, format_segmentation_table
    from radioguide.utils.atomic import write_text_atomic

    if out is not None:
        check_output(out, folder=False, overwrite=overwrite)
    cfg = load_train_config(config)
    data = build_dataset(cfg.data, (cfg.height, cfg.width), train=False)
    rows = []
    for ck in checkpoint:
        model = load_model(ck, kind="segmentation")
        with progress_bar(f"evaluating {ck.name}", len(data)) as update:
            result = evaluate_segmentation(model, data, progress=update)
        variant = getattr(model.config, "variant", "")
        rows.append((f"{model.name}{f' {variant}' if variant else ''} ({ck.parent.name})",
                     result))
    trivial = max(r.trivial_iou for _, r in rows)
    text = (format_segmentation_table(rows, f"{len(data)} images, {rows[0][1].scores.n_images} "
                                            f"with masks") +
            f"\n\nbest constant predictor: IoU {100 * trivial:.2f} %\n")
    typer.echo(text)
    if out is not None:
        write_text_atomic(out, text)


@seg_app.command("predict")
@handle_errors
def predict_cmd(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="Trained checkpoint."),
    images: Path = typer.Option(..., "--images", help="Image, image folder or video."),
    out: Path = typer.Option(..., "--out", help="Output folder (mask/NAME.png, 255 = tool)."),
    backend: str = typer.Option("torch", "--backend", help="torch or onnx."),
    threshold: float = typer.Option(0.5, "--threshold", min=0.0, max=1.0,
                                    help="Tool probability threshold."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Tool masks of each frame."""
    import cv2
    import numpy as np

    from radioguide.segmentation.inference import NetworkSegmenter
    from radioguide.utils.atomic import atomic_path

    check_output(out, folder=True, overwrite=overwrite)
    frames = read_frames(images)
    segmenter = NetworkSegmenter(checkpoint, backend=backend, threshold=threshold)
    with progress_bar("segmenting", len(frames)) as update:
        for k, (name, rgb) in enumerate(frames):
            mask = segmenter.predict_mask(rgb)
            with atomic_path(out / "mask" / f"{name}.png") as tmp:
                cv2.imwrite(str(tmp), mask.astype(np.uint8) * 255)
            update(k + 1, len(frames))
    typer.echo(f"{len(frames)} masks in {out / 'mask'} ({backend})")


@seg_app.command("export")
@handle_errors
def export_cmd(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="Trained checkpoint."),
    out: Path = typer.Option(..., "--out", help="ONNX file to write."),
    height: int = typer.Option(None, "--height", help="Input height (default: training)."),
    width: int = typer.Option(None, "--width", help="Input width (default: training)."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Export to ONNX (input 'images' in [0, 1], output 'tool_probability'), checked."""
    import numpy as np
    import torch

    from radioguide.learn.checkpoint import load_checkpoint, load_model
    from radioguide.learn.export import onnx_session
    from radioguide.segmentation.inference import ToolProbability, export_segmenter

    check_output(out, folder=False, overwrite=overwrite)
    cfg = load_checkpoint(checkpoint).get("train_config", {})
    h, w = height or int(cfg.get("height", 192)), width or int(cfg.get("width", 384))
    model = load_model(checkpoint, kind="segmentation")
    export_segmenter(model, out, h, w)
    x = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        ref = ToolProbability(model)(x).numpy()
    sess = onnx_session(out)
    got = sess.run(["tool_probability"], {"images": x.numpy()})[0]
    typer.echo(f"wrote {out}: {w} x {h}; ONNX Runtime vs PyTorch max probability difference "
               f"{float(np.max(np.abs(got - ref))):.2e}")
