"""Self-supervised depth on the phantom under a fixed CPU budget (issue 6; thesis Tables 4-5).

Trains, each for the same wall-clock budget on the same phantom pairs at low resolution:
M3Depth (3D geometric consistency + blind masking), M3Depth without both (the Monodepth1
baseline of thesis Table 5.3), M3Depth without the blind mask, and SADepth. Each is evaluated
on held-out phantom frames (another scene seed) beside OpenCV SGBM on the same pairs and the
untrained network, metric (the rig's baseline fixes the scale) and with per-frame median
scaling, depth capped at 150 mm. The thesis's SCARED numbers are printed for reference: they are
on real data after days of GPU training, not comparable in value.

Run: ``.venv/bin/python bench/depth_train.py [--minutes M] [--quick]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from radioguide.learn import (
    EvalProtocol,
    TrainConfig,
    build_method,
    evaluate,
    evaluate_sgbm,
    format_table,
    load_model,
    train,
)
from radioguide.phantom.stereo_data import PhantomStereo

THESIS_SCARED = [  # thesis Table 5.3 (SCARED, median-scaled)
    ("Mono1 (thesis, SCARED)", "no", "no", (0.257, 20.649, 33.796, 0.404, 0.696, 0.837, 0.877)),
    ("M3Depth w/o mask (thesis)", "yes", "no", (0.150, 3.069, 13.671, 0.249, 0.754, 0.910, 0.956)),
    ("M3Depth (thesis, SCARED)", "yes", "yes", (0.116, 1.822, 9.274, 0.139, 0.865, 0.983, 0.997)),
]

VARIANTS = [
    ("M3Depth", "m3depth", {}),
    ("M3Depth w/o mask", "m3depth", {"use_blind_mask": False}),
    ("Monodepth1 (M3Depth w/o 3D loss, mask)", "m3depth",
     {"use_3d_loss": False, "use_blind_mask": False}),
    ("SADepth", "sadepth", {}),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=4.0, help="Training budget per variant.")
    parser.add_argument("--quick", action="store_true", help="1 minute each, fewer frames.")
    args = parser.parse_args()
    minutes = 1.0 if args.quick else args.minutes
    size = (128, 160)
    torch.set_num_threads(max(1, torch.get_num_threads()))
    t0 = time.perf_counter()
    test = PhantomStereo(8 if args.quick else 24, size, seed=1001)
    print(f"phantom: train 96 pairs (seed 1), test {len(test)} pairs (seed 1001), "
          f"{size[1]} x {size[0]} px, {minutes:g} min of CPU training per variant "
          f"({torch.get_num_threads()} threads)")
    results = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        for name, method, options in VARIANTS:
            cfg = TrainConfig.from_dict({
                "method": method, "model": options,
                "data": {"kind": "phantom", "frames": 96, "seed": 1},
                "height": size[0], "width": size[1], "batch_size": 6, "epochs": 10_000,
                "lr": 1e-3, "max_seconds": 60.0 * minutes, "out": str(Path(tmp) / name),
                "checkpoint_every": 10_000, "log_every": 50})
            run = train(cfg)
            model = load_model(run.checkpoint)
            gc = "yes" if options.get("use_3d_loss", method == "m3depth") else "no"
            mask = "yes" if options.get("use_blind_mask", method == "m3depth") else "no"
            label = f"{name} ({run.steps} steps)"
            for median in (False, True):
                r = evaluate(model, test, EvalProtocol(median_scaling=median))
                results[median].append((label, gc, mask, r))
            print(f"  {name}: {run.steps} steps in {run.seconds:.0f} s, loss {run.first_loss:.3f}"
                  f" -> {run.last_loss:.3f}, reconstruction SSIM "
                  f"{100 * results[False][-1][3].ssim_mean:.1f}")
        torch.manual_seed(0)
        untrained = build_method("m3depth")
        for median in (False, True):
            results[median].append(("untrained M3Depth", "-", "-",
                                    evaluate(untrained, test, EvalProtocol(median_scaling=median))))
            results[median].append(("SGBM (OpenCV, baseline)", "-", "-",
                                    evaluate_sgbm(test, EvalProtocol(median_scaling=median))))
    coverage = results[False][-1][3].coverage
    print()
    print(format_table(results[False], "Metric depth (scale from the stereo baseline), held-out "
                                       "phantom, cap 150 mm"))
    print()
    print(format_table(results[True], "Median-scaled depth (thesis protocol), held-out phantom"))
    print(f"\nSGBM is scored on its valid pixels ({100 * coverage:.0f} % of the ground truth); "
          f"the networks on every ground-truth pixel.")
    print("\nReference, thesis Table 5.3 on SCARED (real data, days of GPU training):")
    head = "| Method | 3GC | Blind masking | Abs Rel | Sq Rel | RMSE | RMSE log | d<1.25 | " \
           "d<1.25^2 | d<1.25^3 |"
    print(head)
    print("|" + "|".join("---" for _ in range(10)) + "|")
    for name, gc, mask, vals in THESIS_SCARED:
        print("| " + " | ".join([name, gc, mask, *[f"{v:.3f}" for v in vals]]) + " |")
    print("Best published self-supervised on SCARED: Abs Rel ~0.05.")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
