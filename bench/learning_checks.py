"""Short trainings that must learn something, beside the baseline each must beat (issue 20).

These were tests until issue 20: where 36-150 optimiser steps land differs between CPUs (vector
kernels and thread counts change the float sums), so a fixed margin over a baseline failed on
some machines. Here each is run for several seeds and printed beside its baseline, measured in
the same run; the tests keep the checks that do not depend on luck (gradients, memorising a
tiny set, resume = straight run).

| check | trained | baseline |
|---|---|---|
| M3Depth / SADepth, 36 steps on 12 phantom pairs | Abs Rel on held-out pairs | the untrained net |
| U-Net, 40 steps on the exact masks | IoU on held-out frames | best constant predictor |
| SDSNet, 45 steps at 128 x 192 | IoU on held-out frames | best constant predictor |
| sensing net (ResNet18 + MLP), 150 steps, Coffbee phantom | mean 2D error, px | mean label |

Run: ``.venv/bin/python bench/learning_checks.py [--seeds 0 1 2]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from radioguide.learn import TrainConfig, build_method, load_model, train
from radioguide.learn.config import DataConfig
from radioguide.learn.evaluate import EvalProtocol, evaluate
from radioguide.phantom.stereo_data import PhantomStereo
from radioguide.segmentation import evaluate_segmentation


def _phantom_run(tmp: Path, method: str, steps: int, seed: int, **kw: object) -> Path:
    data = {"kind": "phantom", "frames": 12, "seed": 1, **kw.pop("data", {})}  # type: ignore[dict-item]
    cfg = TrainConfig.from_dict({
        "method": method, "data": data,
        "height": 64, "width": 96, "batch_size": 4, "epochs": 100, "lr": 1e-3,
        "max_steps": steps, "log_every": 1, "checkpoint_every": 1000, "seed": seed,
        "out": str(tmp / f"{method}{seed}"), **kw})
    return train(cfg).checkpoint


def depth_row(tmp: Path, method: str, seed: int) -> tuple[str, float, float]:
    torch.manual_seed(seed)
    untrained = build_method(method)
    held_out = PhantomStereo(6, (64, 96), seed=50)
    before = evaluate(untrained, held_out, EvalProtocol()).metrics["abs_rel"]
    after = evaluate(load_model(_phantom_run(tmp, method, 36, seed)), held_out,
                     EvalProtocol()).metrics["abs_rel"]
    return f"{method} Abs Rel (untrained)", after, before


def segmentation_row(tmp: Path, method: str, seed: int) -> tuple[str, float, float]:
    if method == "unet":
        ck = _phantom_run(tmp, "unet", 40, seed)
        held_out = PhantomStereo(6, (64, 96), seed=60)
    else:
        ck = _phantom_run(tmp, "sdsnet", 45, seed, model={"encoder": "resnet18"}, height=128,
                          width=192, data={"frames": 16})
        held_out = PhantomStereo(6, (128, 192), seed=60)
    scores = evaluate_segmentation(load_model(ck), held_out)
    return f"{method} IoU (constant predictor)", scores.scores.iou, scores.trivial_iou


def sensing_row(tmp: Path, root: Path, seed: int) -> tuple[str, float, float]:
    from radioguide.sensing.evaluate import (
        dataset_intrinsics,
        mean_point,
        predict_points,
        score_predictions,
    )
    from radioguide.sensing.jerry import JerryDataset

    cfg = TrainConfig(method="sensing", model={"backbone": "resnet18", "points": "mlp"},
                      data=DataConfig(kind="jerry", path=str(root), split="train",
                                      augment=False),
                      height=64, width=64, batch_size=8, epochs=1000, max_steps=150, lr=3e-4,
                      out=str(tmp / f"sensing{seed}"), checkpoint_every=1000, amp=False,
                      device="cpu", seed=seed)
    model = load_model(train(cfg).checkpoint)
    ids = [ln.split(".")[0] for s in ("val", "test")
           for ln in (root / f"{s}.txt").read_text().splitlines() if ln]
    held_out = JerryDataset(root, "all", (64, 64), ids=ids)
    K = dataset_intrinsics(root)
    net = score_predictions(predict_points(model, held_out)[0], held_out, K)
    guess = mean_point(JerryDataset(root, "train", (64, 64)))
    mean = score_predictions(np.repeat(guess[None], len(held_out), axis=0), held_out, K)
    return "sensing mean px (mean label)", net.mean_px, mean.mean_px


def main() -> None:
    from radioguide.sim import LaparoscopeConfig, SceneConfig
    from radioguide.sim.dataset import DatasetRequest, write_dataset

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="radioguide-learning-"))
    coffbee = tmp / "coffbee"
    scene = SceneConfig(seed=11, laparoscope=LaparoscopeConfig(width=160, height=128))
    write_dataset(DatasetRequest("coffbee", 120, seed=11, stage_steps=1, scene=scene), coffbee)
    checks = [lambda s: depth_row(tmp, "m3depth", s), lambda s: depth_row(tmp, "sadepth", s),
              lambda s: segmentation_row(tmp, "unet", s),
              lambda s: segmentation_row(tmp, "sdsnet", s),
              lambda s: sensing_row(tmp, coffbee, s)]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"CPU capability {torch.backends.cpu.get_cpu_capability()}")
    print("| check (baseline) | seed | trained | baseline | better | s |")
    print("|---|---|---|---|---|---|")
    for check in checks:
        for seed in args.seeds:
            t0 = time.perf_counter()
            name, trained, baseline = check(seed)
            better = trained > baseline if "IoU" in name else trained < baseline
            print(f"| {name} | {seed} | {trained:.3f} | {baseline:.3f} | "
                  f"{'yes' if better else 'NO'} | {time.perf_counter() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
