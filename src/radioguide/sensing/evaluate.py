"""Evaluate sensing-point detectors on Jerry / Coffbee frames in the thesis's format.

Every detector gives one (x, y) per frame in the original camera0 pixels (NaN where it found
nothing); :func:`score_predictions` scores them against the laser labels, in 3D too where the
dataset has depth (``depthGT``) and intrinsics (``calibration.yaml`` beside it, or given).
:func:`format_sensing_table` lays several detectors out as thesis Tables 7.1-7.3, with the
failure rate of Table 7.1.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from radioguide.sensing.area_metrics import SensingAreaScores, sensing_area_scores
from radioguide.sensing.jerry import JerryDataset
from radioguide.sensing.jerry_folder import normalised_to_pixels
from radioguide.sensing.learned import collate_sensing

__all__ = ["SensingEvalRow", "dataset_intrinsics", "format_sensing_table", "mean_point",
           "predict_points", "score_predictions"]


@dataclass(frozen=True)
class SensingEvalRow:
    """One detector's scores, failure rate and speed."""

    name: str
    scores: SensingAreaScores
    frames_per_s: float = float("nan")

    @property
    def failure_rate(self) -> float:
        """Fraction of frames without a prediction."""
        return 1.0 - self.scores.n_scored_2d / max(1, self.scores.n_frames)


@torch.no_grad()
def predict_points(model: nn.Module, dataset: JerryDataset, batch_size: int = 8,
                   device: torch.device | str = "cpu",
                   progress: Callable[[int, int], None] | None = None
                   ) -> tuple[NDArray[np.float64], float]:
    """Predictions of a :class:`~radioguide.sensing.learned.SensingAreaNet` in pixels.

    Returns:
        (N, 2) (x, y) in each frame's original camera0 pixels, and the frames per second of
        the network alone (batch ``batch_size``, data loading excluded).
    """
    model = model.to(device).eval()
    n = len(dataset)
    out = np.empty((n, 2))
    seconds = 0.0
    for start in range(0, n, batch_size):
        idx = list(range(start, min(n, start + batch_size)))
        batch = collate_sensing([dataset[i] for i in idx]).to(device)
        t0 = time.perf_counter()
        norm = model(batch.image, batch.points)
        if str(device).startswith("cuda"):
            torch.cuda.synchronize()
        seconds += time.perf_counter() - t0
        norm_np = norm.double().cpu().numpy()
        for k, i in enumerate(idx):
            out[i] = normalised_to_pixels(norm_np[k], batch.scale[k].cpu().numpy(),
                                          batch.offset[k].cpu().numpy(), dataset.size)
        if progress is not None:
            progress(idx[-1] + 1, n)
    return out, n / seconds if seconds > 0 else float("nan")


def mean_point(train: JerryDataset) -> NDArray[np.float64]:
    """The mean training label (x, y), px: the predictor every learned model must beat."""
    return np.mean([f.target_px for f in train.frames], axis=0)


def dataset_intrinsics(root: str | Path, calibration: str | Path | None = None
                       ) -> NDArray[np.float64] | None:
    """camera0's intrinsics ``M1`` from ``calibration`` or ``ROOT/calibration.yaml``, if any.

    A one-camera file (``M1 D1``) will do: only camera0's intrinsics are used.
    """
    from radioguide.geometry.stereo import load_camera_calibration

    path = Path(calibration) if calibration is not None else Path(root) / "calibration.yaml"
    if not path.is_file():
        return None
    return load_camera_calibration(path).K


def score_predictions(pred_px: NDArray[np.floating], dataset: JerryDataset,
                      K: NDArray[np.floating] | None = None) -> SensingAreaScores:
    """Score (N, 2) pixel predictions against the dataset's labels (3D with depth and ``K``)."""
    truth = np.array([f.target_px for f in dataset.frames])
    depths: list[NDArray | None] | None = None
    if K is not None and any(f.depth is not None for f in dataset.frames):
        depths = [np.load(f.depth) if f.depth is not None else None for f in dataset.frames]
    return sensing_area_scores(pred_px, truth, depths, K if depths is not None else None)


def _fmt(value: float, digits: int = 1) -> str:
    return "-" if not np.isfinite(value) else f"{value:.{digits}f}"


def format_sensing_table(rows: Sequence[SensingEvalRow], title: str = "",
                         reference: dict[str, str] | None = None) -> str:
    """A Markdown table, one column per detector, laid out like thesis Table 7.2.

    ``reference`` adds a column (e.g. the thesis's best) of ready-formatted values keyed by the
    row names ``2D Mean E.``, ``2D Std.``, ``2D Median``, ``R2 Score``, ``3D Mean E.``,
    ``3D Std.``, ``3D Median``.
    """
    ref = reference or {}
    names = [r.name for r in rows] + (["thesis (ref.)"] if ref else [])
    lines = [f"**{title}**", ""] if title else []
    lines += ["| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    table = [("Failure rate", [f"{r.failure_rate:.0%}" for r in rows]),
             ("2D Mean E.", [_fmt(r.scores.mean_px) for r in rows]),
             ("2D Std.", [_fmt(r.scores.std_px) for r in rows]),
             ("2D Median", [_fmt(r.scores.median_px) for r in rows]),
             ("R2 Score", [_fmt(r.scores.r2, 2) for r in rows]),
             ("3D Mean E.", [_fmt(r.scores.mean_mm) for r in rows]),
             ("3D Std.", [_fmt(r.scores.std_mm) for r in rows]),
             ("3D Median", [_fmt(r.scores.median_mm) for r in rows]),
             ("Frames scored 2D / 3D", [f"{r.scores.n_scored_2d} / {r.scores.n_scored_3d}"
                                        for r in rows]),
             ("Frames/s", [_fmt(r.frames_per_s) for r in rows])]
    for label, values in table:
        cells = values + ([ref.get(label, "")] if ref else [])
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
