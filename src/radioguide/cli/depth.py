"""``radioguide depth train|eval|predict|export``: the self-supervised depth networks."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import typer

if TYPE_CHECKING:
    from radioguide.geometry.stereo import Rectification

from radioguide.cli.common import OVERWRITE, check_output, handle_errors, progress_bar, read_frames

depth_app = typer.Typer(no_args_is_help=True, help="Self-supervised depth (SADepth, M3Depth): "
                        "train, evaluate, predict, export to ONNX.")


@depth_app.command("train")
@handle_errors
def train_cmd(
    config: Path = typer.Option(..., "--config", help="Training config YAML (docs/depth.md)."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/last.pt."),
    out: str = typer.Option(None, "--out", help="Run folder (overrides the config's 'out')."),
    max_steps: int = typer.Option(None, "--max-steps", help="Stop after this many steps."),
    device: str = typer.Option(None, "--device", help="auto, cpu, cuda or cuda:N."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Start again in a run folder "
                                   "that holds a run (else --resume continues it)."),
) -> None:
    """Train SADepth or M3Depth; checkpoints OUT/last.pt, logs OUT/log.csv and TensorBoard."""
    from radioguide.errors import ConfigError
    from radioguide.learn.config import load_train_config
    from radioguide.learn.trainer import train

    cfg = load_train_config(config, out=out, max_steps=max_steps, device=device)
    if resume and overwrite:
        raise ConfigError("--resume continues a run, --overwrite starts again: give one")
    if not resume:
        if (Path(cfg.out) / "last.pt").is_file() and not overwrite:
            raise ConfigError(f"{cfg.out} holds a run (last.pt): --resume continues it, "
                              f"--overwrite starts again")
        check_output(Path(cfg.out), folder=True, overwrite=overwrite)
    if os.environ.get("RANK", "0") != "0":  # torchrun: rank 0 reports
        train(cfg, resume=resume)
        return
    with progress_bar(f"training {cfg.method}", 1) as update:
        result = train(cfg, resume=resume, progress=lambda s, t, _: update(s, t))
    typer.echo(f"{result.steps} steps, loss {result.first_loss:.4f} -> {result.last_loss:.4f}, "
               f"{result.seconds:.0f} s; checkpoint {result.checkpoint}")


@depth_app.command("eval")
@handle_errors
def eval_cmd(
    checkpoint: list[Path] = typer.Option(..., "--checkpoint", help="Checkpoint(s) to compare."),
    config: Path = typer.Option(..., "--config", help="YAML whose 'data' section is the test "
                                "set (a training config works)."),
    median_scaling: bool = typer.Option(False, "--median-scaling",
                                        help="Per-frame median scaling (monocular protocol)."),
    max_depth: float = typer.Option(150.0, "--max-depth", help="Depth cap, mm."),
    sgbm: bool = typer.Option(True, "--sgbm/--no-sgbm", help="Add the OpenCV SGBM baseline."),
    out: Path = typer.Option(None, "--out", help="Write the table as Markdown here."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Abs Rel, Sq Rel, RMSE, RMSE log, delta accuracies and reconstruction SSIM."""
    from radioguide.learn.checkpoint import load_model
    from radioguide.learn.config import build_dataset, load_train_config
    from radioguide.learn.evaluate import EvalProtocol, evaluate, evaluate_sgbm, format_table
    from radioguide.utils.atomic import write_text_atomic

    if out is not None:
        check_output(out, folder=False, overwrite=overwrite)
    cfg = load_train_config(config)
    data = build_dataset(cfg.data, (cfg.height, cfg.width), train=False)
    protocol = EvalProtocol(median_scaling=median_scaling, max_depth_mm=max_depth)
    rows = []
    ssim_lines = []
    for ck in checkpoint:
        model = load_model(ck, kind="depth")
        with progress_bar(f"evaluating {ck.name}", len(data)) as update:
            result = evaluate(model, data, protocol, progress=update)
        mc = model.config
        gc = "yes" if getattr(mc, "use_3d_loss", False) else "no"
        mask = "yes" if getattr(mc, "use_blind_mask", False) else "no"
        rows.append((f"{model.name} ({ck.parent.name})", gc, mask, result))
        ssim_lines.append(f"{ck}: reconstruction SSIM {100 * result.ssim_mean:.1f} "
                          f"(std {result.ssim_std:.3f}), {result.n_frames} frames with depth")
    if not any(r[3].n_frames for r in rows):
        text = "\n".join(["no ground-truth depth in this set: the reconstruction SSIM only "
                          "(the dVPN protocol)", *ssim_lines]) + "\n"
        typer.echo(text)
        if out is not None:
            write_text_atomic(out, text)
        return
    if sgbm:
        rows.append(("SGBM (OpenCV)", "-", "-", evaluate_sgbm(data, protocol)))
        ssim_lines.append(f"SGBM covers {100 * rows[-1][3].coverage:.0f} % of the ground truth")
    table = format_table(rows, f"{'median-scaled' if median_scaling else 'metric'} depth, "
                               f"cap {max_depth:g} mm, {len(data)} pairs")
    text = table + "\n\n" + "\n".join(ssim_lines) + "\n"
    typer.echo(text)
    if out is not None:
        write_text_atomic(out, text)


def _rig_numbers(calib: Path | None, focal_px: float | None, baseline_mm: float | None,
                 size: tuple[int, int], frames: Path | None = None
                 ) -> tuple[float, float, Rectification | None, int]:
    """Rectified focal (px), baseline (mm), the rectification if needed, and its image width.

    With ``frames`` (the images of ``size``), the calibration must be for that size.
    """
    from radioguide.errors import CalibrationError, DataError
    from radioguide.geometry.stereo import load_stereo_calibration, rectified_view

    if calib is not None:
        rig = load_stereo_calibration(calib, image_size=size)
        if frames is not None and rig.left.size != size:
            raise DataError(f"{frames}: frames are {size[0]}x{size[1]} but the calibration is "
                            f"for {rig.left.width}x{rig.left.height}")
        K, baseline, needs = rectified_view(rig)
        return float(K[0, 0]), baseline, rig.rectify() if needs else None, rig.left.width
    if focal_px is None or baseline_mm is None:
        raise CalibrationError("metric depth needs the rig: give --calib, or both --focal-px "
                               "and --baseline-mm")
    return focal_px, baseline_mm, None, size[0]


@depth_app.command("predict")
@handle_errors
def predict_cmd(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="Trained checkpoint."),
    left: Path = typer.Option(..., "--left", help="Left image, image folder or video."),
    right: Path = typer.Option(None, "--right", help="Right images (needed by SADepth)."),
    out: Path = typer.Option(..., "--out", help="Output folder (depth/*.npy, preview/*.png)."),
    calib: Path = typer.Option(None, "--calib", help="Rig YAML (M1 D1 M2 D2 R T)."),
    focal_px: float = typer.Option(None, "--focal-px", help="Without --calib: focal, px."),
    baseline_mm: float = typer.Option(None, "--baseline-mm", help="Without --calib: mm."),
    backend: str = typer.Option("torch", "--backend", help="torch or onnx."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Depth (mm) of each frame, on the rectified left grid."""
    import cv2
    import numpy as np

    from radioguide.depth.inference import NetworkDepth
    from radioguide.geometry.camera import PinholeCamera
    from radioguide.surface.depth_map import SurfaceEstimate
    from radioguide.utils.atomic import atomic_path

    check_output(out, folder=True, overwrite=overwrite)
    frames_l = read_frames(left)
    frames_r = read_frames(right) if right is not None else None
    f, b, rect, _ = _rig_numbers(calib, focal_px, baseline_mm, _size_of(frames_l), left)
    predictor = NetworkDepth(checkpoint, f, b, backend=backend)
    w, h = _size_of(frames_l)
    camera = PinholeCamera(K=np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]]),
                           width=w, height=h)
    n = len(frames_l)
    with progress_bar("predicting depth", n) as update:
        for k, (name, img_l) in enumerate(frames_l):
            img_r = frames_r[k][1] if frames_r is not None else None
            if rect is not None and img_r is not None:
                img_l, img_r = rect.remap(img_l, img_r)
            depth = predictor.predict(img_l, img_r)
            with atomic_path(out / "depth" / f"{name}.npy") as tmp:
                np.save(tmp, depth.astype(np.float32))
            with atomic_path(out / "preview" / f"{name}.png") as tmp:
                preview = SurfaceEstimate(depth, camera, "learned").preview()
                cv2.imwrite(str(tmp), cv2.cvtColor(preview, cv2.COLOR_RGB2BGR))
            update(k + 1, n)
    typer.echo(f"{n} depth maps in {out / 'depth'} ({backend})")


def _size_of(frames: list) -> tuple[int, int]:
    h, w = frames[0][1].shape[:2]
    return w, h


@depth_app.command("export")
@handle_errors
def export_cmd(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="Trained checkpoint."),
    out: Path = typer.Option(..., "--out", help="ONNX file to write."),
    calib: Path = typer.Option(None, "--calib", help="Rig YAML (M1 D1 M2 D2 R T)."),
    focal_px: float = typer.Option(None, "--focal-px",
                                   help="Without --calib: focal at the network size, px."),
    baseline_mm: float = typer.Option(None, "--baseline-mm", help="Without --calib: mm."),
    height: int = typer.Option(None, "--height", help="Network input height (default: training)."),
    width: int = typer.Option(None, "--width", help="Network input width (default: training)."),
    overwrite: bool = OVERWRITE,
) -> None:
    """Export to ONNX (input 'images' in [0, 1], output 'depth_mm') and check it against PyTorch."""
    import numpy as np
    import torch

    from radioguide.depth.inference import DepthInference, export_onnx
    from radioguide.learn.checkpoint import load_checkpoint, load_model
    from radioguide.learn.export import onnx_session

    check_output(out, folder=False, overwrite=overwrite)
    cfg = load_checkpoint(checkpoint).get("train_config", {})
    h = height or int(cfg.get("height", 256))
    w = width or int(cfg.get("width", 320))
    model = load_model(checkpoint, kind="depth")
    f, b, _, calib_width = _rig_numbers(calib, focal_px, baseline_mm, (w, h))
    f *= w / calib_width  # the focal length at the network's input size
    export_onnx(model, out, h, w, f, b)
    x = torch.rand(1, model.in_channels, h, w, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        ref = DepthInference(model, f, b)(x).numpy()
    sess = onnx_session(out)
    got = sess.run(["depth_mm"], {"images": x.numpy()})[0]
    rel = float(np.max(np.abs(got - ref) / np.abs(ref)))
    typer.echo(f"wrote {out}: {w} x {h}, {model.in_channels}-channel input; ONNX Runtime vs "
               f"PyTorch max relative depth difference {rel:.2e}")
