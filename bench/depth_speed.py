"""Depth-network inference speed on this CPU at 256 x 320 (issue 6; thesis: 105 frames/s on a GPU).

M3Depth (ResNet18, monocular input) and SADepth (ResNet18, stacked stereo input), batch 1, with
PyTorch and ONNX Runtime (CPU provider), beside OpenCV SGBM on the same 256 x 320 pair as the
baseline measured in the same run. CUDA is timed too when present.

Run: ``.venv/bin/python bench/depth_speed.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import onnxruntime
import torch

from radioguide.depth import DepthInference, M3Depth, SADepth, export_onnx
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.stereo import StereoRig
from radioguide.phantom.stereo_data import PhantomStereo
from radioguide.surface.stereo import StereoConfig, StereoDepth
from timing import calls_per_second

H, W = 256, 320


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    pair = PhantomStereo(1, (H, W), seed=3)
    left, right, K, baseline, _ = pair.raw(0)
    rows = []
    cam = PinholeCamera(K=K, width=W, height=H)
    rig = StereoRig(left=cam, right=cam, R=np.eye(3), T=np.array([-baseline, 0.0, 0.0]))
    sgbm = StereoDepth(rig, StereoConfig(wls=False))
    rows.append(("SGBM (OpenCV, baseline)", "cv2",
                 calls_per_second(lambda: sgbm.compute(left, right), args.repeats)))
    wls = StereoDepth(rig, StereoConfig(wls=True))
    rows.append(("SGBM + WLS (radioguide stereo)", "cv2",
                 calls_per_second(lambda: wls.compute(left, right), args.repeats)))
    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as tmp:
        for name, method in (("M3Depth", M3Depth()), ("SADepth", SADepth())):
            module = DepthInference(method.eval(), K[0, 0], baseline).eval()
            x = torch.rand(1, method.in_channels, H, W)
            with torch.no_grad():
                rows.append((name, f"torch CPU ({torch.get_num_threads()} threads)",
                             calls_per_second(lambda m=module, x=x: m(x), args.repeats)))
            path = export_onnx(method, Path(tmp) / f"{name}.onnx", H, W, K[0, 0], baseline)
            sess = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
            xn = x.numpy()
            rows.append((name, "ONNX Runtime CPU",
                         calls_per_second(lambda s=sess, xn=xn: s.run(["depth_mm"],
                                                                      {"images": xn}),
                                          args.repeats)))
            if torch.cuda.is_available():
                gpu, xg = module.cuda(), x.cuda()

                def step(m=gpu, xg=xg) -> None:
                    with torch.no_grad():
                        m(xg)
                    torch.cuda.synchronize()

                rows.append((name, "torch CUDA", calls_per_second(step, args.repeats)))
    print(f"depth inference at {W} x {H}, batch 1 (thesis: M3Depth 105 frames/s on a GPU)")
    print(f"{'model':32s} {'backend':26s} {'frames/s':>9s}")
    for name, backend, rate in rows:
        print(f"{name:32s} {backend:26s} {rate:9.1f}")


if __name__ == "__main__":
    main()
