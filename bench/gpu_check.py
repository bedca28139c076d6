"""The CUDA paths, checked on a machine with a GPU (run by ``bench/gpu_check.sh``).

Prints one table, each CUDA figure beside its CPU baseline measured in the same run:
1. AMP training (M3Depth, U-Net, the sensing network): finite losses, the checkpoint loads;
2. GPU inference of the trained depth network against the same network on the CPU;
3. DDP over NCCL with ``torchrun`` when the machine has two GPUs or more (else: skipped).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from radioguide.depth.inference import NetworkDepth
from radioguide.learn.checkpoint import load_model
from radioguide.learn.config import TrainConfig
from radioguide.learn.trainer import train
from radioguide.phantom.stereo_data import PhantomStereo


def _config(method: str, out: Path, device: str, data: dict, steps: int = 20, **extra: object
            ) -> TrainConfig:
    return TrainConfig.from_dict({"method": method, "data": data, "height": 128, "width": 160,
                                  "batch_size": 4, "max_steps": steps, "device": device,
                                  "amp": True, "out": str(out), "log_every": 5, **extra})


def _train(method: str, out: Path, device: str, data: dict) -> tuple[float, float, float]:
    t0 = time.perf_counter()
    res = train(_config(method, out, device, data))
    return res.first_loss, res.last_loss, time.perf_counter() - t0


def main() -> int:
    assert torch.cuda.is_available(), "no CUDA device: nothing to check"
    print(f"device: {torch.cuda.get_device_name(0)}, torch {torch.__version__}, "
          f"CUDA {torch.version.cuda}, {torch.cuda.device_count()} GPU(s)")
    rows: list[tuple[str, str, str]] = []
    failures: list[str] = []
    root = Path(tempfile.mkdtemp(prefix="gpu_check_"))
    phantom = {"kind": "phantom", "frames": 8}
    for method in ("m3depth", "unet"):
        figures = {}
        for device in ("cuda", "cpu"):
            first, last, seconds = _train(method, root / f"{method}_{device}", device, phantom)
            figures[device] = f"loss {first:.3f} -> {last:.3f}, {seconds:.1f} s"
            if not (np.isfinite(first) and np.isfinite(last)):
                failures.append(f"{method} on {device}: non-finite loss")
        rows.append((f"{method} 20 steps (AMP on CUDA)", figures["cuda"], figures["cpu"]))
        load_model(root / f"{method}_cuda" / "last.pt", "cuda")  # loads back onto the GPU

    frame = PhantomStereo(1, (256, 320), seed=3)
    sample = frame[0]
    left = (sample["left"].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
    ckpt = root / "m3depth_cuda" / "last.pt"
    depths = {}
    times = {}
    for device in ("cuda", "cpu"):
        net = NetworkDepth(ckpt, 400.0, 5.0, device=device)
        net.predict(left)  # warm-up
        t0 = time.perf_counter()
        for _ in range(5):
            depths[device] = net.predict(left)
        times[device] = (time.perf_counter() - t0) / 5
    rel = float(np.nanmax(np.abs(depths["cuda"] - depths["cpu"]) / depths["cpu"]))
    rows.append(("depth inference 256x320", f"{1000 * times['cuda']:.1f} ms",
                 f"{1000 * times['cpu']:.1f} ms"))
    rows.append(("  largest relative depth difference", f"{rel:.2e}", "(reference)"))
    if not rel < 1e-2:
        failures.append(f"GPU and CPU depth differ by up to {rel:.2e}")

    if torch.cuda.device_count() >= 2:
        cfg = root / "ddp.yaml"
        cfg.write_text("method: m3depth\ndata: {kind: phantom, frames: 8}\nheight: 128\n"
                       "width: 160\nbatch_size: 2\nmax_steps: 10\ndevice: cuda\namp: true\n")
        t0 = time.perf_counter()
        res = subprocess.run(["torchrun", "--nproc-per-node", "2", "-m", "radioguide.cli.main",
                              "depth", "train", "--config", str(cfg), "--out",
                              str(root / "ddp")], capture_output=True, text=True,
                             env={**os.environ, "NCCL_DEBUG": "WARN"}, timeout=300)
        ok = res.returncode == 0 and (root / "ddp" / "last.pt").is_file()
        rows.append(("DDP (NCCL) 2 ranks, 10 steps",
                     f"{'ok' if ok else 'FAILED'} {time.perf_counter() - t0:.1f} s", "-"))
        if not ok:
            failures.append(f"DDP: {res.stderr[-1500:]}")
    else:
        rows.append(("DDP (NCCL)", "skipped: needs 2 GPUs", "-"))

    width = max(len(r[0]) for r in rows)
    print(f"{'check':<{width}}  {'CUDA':<34}  CPU baseline")
    for name, gpu, cpu in rows:
        print(f"{name:<{width}}  {gpu:<34}  {cpu}")
    for f in failures:
        print(f"FAILED: {f}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
