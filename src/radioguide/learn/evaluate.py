"""Depth evaluation: the seven metrics per frame (averaged), reconstruction SSIM, SGBM baseline.

Protocol options follow the field: ``median_scaling`` (monocular protocol: per-frame scale
``median(gt) / median(pred)``) or metric depth through the rig's baseline, a depth cap
(``max_depth_mm``, e.g. 150 mm), and ground truth 0/NaN meaning unknown. The SSIM score is the
dVPN protocol (M. Ye et al. 2017; thesis Table 4.1): the mean 3 x 3 SSIM between the right
image and its reconstruction from the left one with the predicted right disparity (for a
network that predicts only the left disparity, the left image rebuilt from the right one).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.stereo import StereoRig
from radioguide.learn.batch import collate_stereo
from radioguide.learn.method import SelfSupervisedDepth
from radioguide.learn.metrics import DepthMetrics, depth_metrics
from radioguide.learn.photometric import ssim, warp_horizontal
from radioguide.surface.stereo import StereoConfig, StereoDepth

__all__ = ["EvalProtocol", "EvalResult", "METRIC_NAMES", "evaluate", "evaluate_sgbm",
           "format_table"]

METRIC_NAMES = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
_HEADERS = ("Abs Rel", "Sq Rel", "RMSE", "RMSE log", "d<1.25", "d<1.25^2", "d<1.25^3")


@dataclass(frozen=True)
class EvalProtocol:
    """How predictions are compared with the ground truth."""

    median_scaling: bool = False
    max_depth_mm: float = 150.0
    min_depth_mm: float = 1e-3


@dataclass
class EvalResult:
    """Mean metrics over the frames with ground truth, and the reconstruction SSIM."""

    metrics: dict[str, float]
    n_frames: int
    ssim_mean: float = float("nan")
    ssim_std: float = float("nan")
    coverage: float = 1.0
    per_frame: list[DepthMetrics] = field(default_factory=list)

    def row(self) -> list[float]:
        """The seven metrics in table order."""
        return [self.metrics[k] for k in METRIC_NAMES]


def _mean_metrics(per_frame: list[DepthMetrics]) -> dict[str, float]:
    if not per_frame:
        raise DataError("no frame with valid ground truth to evaluate")
    return {k: float(np.mean([getattr(m, k) for m in per_frame])) for k in METRIC_NAMES}


@torch.no_grad()
def evaluate(model: SelfSupervisedDepth, dataset: Sequence, protocol: EvalProtocol | None = None,
             batch_size: int = 8, device: torch.device | str = "cpu",
             progress: Callable[[int, int], None] | None = None) -> EvalResult:
    """Evaluate a depth method on a dataset of stereo samples.

    Raises:
        DataError: If no sample carries valid ground truth (the SSIM alone needs none: then
            the metrics are NaN and ``n_frames`` 0).
    """
    protocol = protocol or EvalProtocol()
    model = model.to(device).eval()
    per_frame: list[DepthMetrics] = []
    ssims: list[float] = []
    n = len(dataset)
    for start in range(0, n, batch_size):
        batch = collate_stereo([dataset[i] for i in range(start, min(n, start + batch_size))])
        batch = batch.to(device)
        s = model(model.network_input(batch.left, batch.right))[0]
        f, b = batch.focal_px, batch.baseline_mm
        depth = model.depth_from_sigmoid(s[:, :1], f, b)
        if s.shape[1] > 1:  # the right view rebuilt from the left one (dVPN protocol)
            rec = warp_horizontal(batch.left, model.disparity_px(s[:, 1:2], f, b), +1.0)
            target = batch.right
        else:  # a left-only network: the left view rebuilt from the right one
            rec = warp_horizontal(batch.right, model.disparity_px(s[:, :1], f, b), -1.0)
            target = batch.left
        ssims += ssim(rec, target).mean(dim=(1, 2, 3)).cpu().tolist()
        for k in range(depth.shape[0]):
            if not bool(batch.has_depth[k]):
                continue
            gt = batch.depth[k, 0].cpu().numpy()
            try:
                per_frame.append(depth_metrics(depth[k, 0].cpu().numpy(), gt,
                                               protocol.max_depth_mm, protocol.min_depth_mm,
                                               protocol.median_scaling))
            except DataError:
                continue  # a frame without valid ground truth in range
        if progress is not None:
            progress(min(n, start + batch_size), n)
    metrics = (_mean_metrics(per_frame) if per_frame
               else dict.fromkeys(METRIC_NAMES, float("nan")))
    return EvalResult(metrics, len(per_frame), float(np.mean(ssims)), float(np.std(ssims)),
                      per_frame=per_frame)


def _rig_of(K: NDArray[np.float64], baseline_mm: float, width: int, height: int) -> StereoRig:
    cam = PinholeCamera(K=K, width=width, height=height)
    return StereoRig(left=cam, right=cam, R=np.eye(3), T=np.array([-baseline_mm, 0.0, 0.0]))


def evaluate_sgbm(dataset: Sequence, protocol: EvalProtocol | None = None,
                  min_depth_mm: float = 30.0) -> EvalResult:
    """The classical baseline: OpenCV SGBM (no WLS) on the same pairs, on its valid pixels.

    ``coverage`` is the share of ground-truth pixels SGBM gives a depth for.
    """
    protocol = protocol or EvalProtocol()
    per_frame: list[DepthMetrics] = []
    covered = total = 0
    matcher: StereoDepth | None = None
    for i in range(len(dataset)):
        sample = dataset[i]
        if not bool(sample["has_depth"]):
            continue
        left = (sample["left"].permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8)
        right = (sample["right"].permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8)
        h, w = left.shape[:2]
        if matcher is None:
            rig = _rig_of(sample["K"].double().numpy(), float(sample["baseline_mm"]), w, h)
            matcher = StereoDepth(rig, StereoConfig(wls=False, block_size=3,
                                                    min_depth_mm=min_depth_mm,
                                                    max_depth_mm=10 * protocol.max_depth_mm))
        pred = matcher.compute(left, right).depth
        gt = sample["depth"][0].numpy()
        valid_gt = (gt > protocol.min_depth_mm) & (gt < protocol.max_depth_mm)
        ok = valid_gt & (pred > 0)
        covered += int(ok.sum())
        total += int(valid_gt.sum())
        try:
            per_frame.append(depth_metrics(np.where(pred > 0, pred, np.nan), gt,
                                           protocol.max_depth_mm, protocol.min_depth_mm,
                                           protocol.median_scaling))
        except DataError:
            continue
    return EvalResult(_mean_metrics(per_frame), len(per_frame),
                      coverage=covered / max(total, 1), per_frame=per_frame)


def format_table(rows: Sequence[tuple[str, str, str, EvalResult]], title: str = "") -> str:
    """An ablation table in the thesis's format (Table 5.3): method, 3GC, blind masking, metrics.

    Args:
        rows: ``(method, 3gc, blind masking, result)``; the middle two as text (e.g. "yes").
        title: Optional caption line.
    """
    head = ["Method", "3GC", "Blind masking", *_HEADERS]
    lines = [title] if title else []
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "|".join("---" for _ in head) + "|")
    for name, gc, mask, result in rows:
        vals = [f"{v:.3f}" for v in result.row()]
        lines.append("| " + " | ".join([name, gc, mask, *vals]) + " |")
    return "\n".join(lines)
