"""SDSNet on the phantom under a fixed CPU budget (issue 7; thesis Tables 6.1-6.3).

A U-Net teacher is trained on the phantom's exact tool masks; its masks on the training pairs
are the semi-ground truth. Then, each for the same wall-clock budget on those pairs: SDSNet with
fusion, without fusion, segmentation only (ResNet50 encoder, as in the thesis), and a plain
U-Net (the baseline). All are scored on held-out phantom frames against the exact masks: IoU and
Dice (per image, averaged; an image with no tool in both counts 1), the depth branch's SSIM
(left view rebuilt from the right one), beside the best constant predictor. Inference frames/s
at 192 x 384 (the thesis size; thesis: 172 frames/s on a GPU) with PyTorch and ONNX Runtime.

Run: ``.venv/bin/python bench/sdsnet.py [--minutes M] [--quick]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import onnxruntime
import torch

from radioguide.learn import TrainConfig, build_method, load_model, train
from radioguide.phantom.stereo_data import PhantomStereo
from radioguide.segmentation import evaluate_segmentation, format_segmentation_table
from radioguide.segmentation.inference import ToolProbability, export_segmenter
from timing import calls_per_second

SIZE = (128, 256)
VARIANTS = [
    ("SDSNet (fusion)", "sdsnet", {"variant": "fusion"}),
    ("SDSNet w/o fusion", "sdsnet", {"variant": "no_fusion"}),
    ("segmentation only", "sdsnet", {"variant": "seg_only"}),
    ("U-Net (baseline)", "unet", {}),
]


def _train(out: Path, method: str, model: dict, minutes: float, teacher: Path | None) -> Path:
    data = {"kind": "phantom", "frames": 96, "seed": 1}
    if teacher is not None:
        data["teacher"] = str(teacher)
    cfg = TrainConfig.from_dict({
        "method": method, "model": model, "data": data, "height": SIZE[0], "width": SIZE[1],
        "batch_size": 6, "epochs": 10_000, "lr": 1e-3,
        "max_seconds": 60.0 * minutes, "out": str(out), "checkpoint_every": 10_000,
        "log_every": 20})
    run = train(cfg)
    print(f"  {out.name}: {run.steps} steps in {run.seconds:.0f} s, loss {run.first_loss:.3f} -> "
          f"{run.last_loss:.3f}")
    return run.checkpoint


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=3.0, help="Budget per network.")
    parser.add_argument("--quick", action="store_true", help="1 minute each.")
    args = parser.parse_args()
    minutes = 1.0 if args.quick else args.minutes
    t0 = time.perf_counter()
    test = PhantomStereo(24, SIZE, seed=1001)
    print(f"phantom {SIZE[1]} x {SIZE[0]}: 96 training pairs (seed 1), {len(test)} held-out "
          f"(seed 1001); {minutes:g} min of CPU per network, {torch.get_num_threads()} threads")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        teacher = _train(Path(tmp) / "teacher", "unet", {}, minutes, None)
        teacher_result = evaluate_segmentation(load_model(teacher), test)
        for name, method, options in VARIANTS:
            ck = _train(Path(tmp) / f"{method}_{options.get('variant', 'plain')}", method, options,
                        minutes, teacher)
            rows.append((name, evaluate_segmentation(load_model(ck), test)))
    rows.append(("teacher U-Net (exact masks)", teacher_result))
    print()
    print(format_segmentation_table(rows, "Held-out phantom frames, exact tool masks"))
    print(f"best constant predictor: IoU {100 * rows[0][1].trivial_iou:.2f} %")
    print("thesis (its data): SDSNet IoU 74.92 %, Dice 85.63 %")
    print(f"\ninference at 384 x 192, batch 1 ({torch.get_num_threads()} threads):")
    x = torch.rand(1, 3, 192, 384)
    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as tmp:
        for name, method, options in VARIANTS:
            module = ToolProbability(build_method(method, **options)).eval()
            with torch.no_grad():
                rate_t = calls_per_second(lambda m=module: m(x))
            path = export_segmenter(module.model, Path(tmp) / "m.onnx", 192, 384)
            sess = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
            rate_o = calls_per_second(
                lambda s=sess: s.run(["tool_probability"], {"images": x.numpy()}))
            print(f"  {name:24s} torch {rate_t:6.1f} frames/s   ONNX Runtime {rate_o:6.1f} "
                  f"frames/s")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
