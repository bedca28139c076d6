"""The segmentation baseline of thesis Table 7.1: a U-Net that segments the sensing spot.

The network sees only the laser-off image (as in surgery) and is trained to paint a disc at the
laser ground truth; the spot is the centroid of the largest predicted component. A frame whose
map is all background has no spot: it is a failure, counted in the failure rate, and the error
is reported on the valid frames only (the thesis's protocol). The thesis found 22-34 % failures
with TransUNet / Swin-UNet because nothing in a laser-off image marks the spot.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn
from torch.utils.data import Dataset

from radioguide.learn.batch import collate_stereo
from radioguide.sensing.jerry import JerryDataset
from radioguide.sensing.jerry_folder import fit_geometry, normalised_to_pixels

if TYPE_CHECKING:
    from radioguide.learn.config import DataConfig

__all__ = ["JerrySpotMasks", "jerry_spot_dataset", "predict_spots", "spot_centre", "spot_pixel"]


class JerrySpotMasks(Dataset):
    """Jerry / Coffbee frames as segmentation samples: camera0's image and a disc at the label.

    Args:
        root: The dataset folder.
        split: Split file name (``train``, ``val``, ``test``) or ``all``.
        size: (H, W) network input (multiples of 16 for the U-Net).
        fit: ``resize`` or ``pad`` (never a crop).
        spot_radius_px: Radius of the target disc in network-input pixels.
        ids: Optional subset of frame ids.

    Samples have the :class:`~radioguide.learn.batch.StereoBatch` fields (the right image is
    the left one: the baseline is mono; no depth), so the shared ``unet`` method trains on them.
    """

    def __init__(self, root: str | Path, split: str = "train", size: tuple[int, int] = (224, 224),
                 fit: str = "resize", spot_radius_px: float = 4.0,
                 ids: list[str] | None = None) -> None:
        self.frames_dataset = JerryDataset(root, split, size, stereo=False, fit=fit, ids=ids)
        self.problems = self.frames_dataset.problems
        self.size = size
        self.spot_radius_px = spot_radius_px

    def __len__(self) -> int:
        return len(self.frames_dataset)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        s = self.frames_dataset[index]
        h, w = self.size
        centre = s["target"].numpy() * np.array([w, h])  # continuous: pixel j spans [j, j+1)
        yy, xx = np.mgrid[0:h, 0:w] + 0.5
        disc = ((xx - centre[0]) ** 2 + (yy - centre[1]) ** 2
                <= self.spot_radius_px ** 2).astype(np.float32)
        image = s["image"]
        return {"left": image, "right": image.clone(), "K": torch.eye(3),
                "baseline_mm": torch.tensor(1.0), "depth": torch.zeros(1, h, w),
                "has_depth": torch.tensor(False), "mask": torch.from_numpy(disc)[None],
                "has_mask": torch.tensor(True)}


def spot_centre(probability: NDArray[np.floating], threshold: float = 0.5
                ) -> NDArray[np.float64]:
    """Probability-weighted centroid (x, y) of the largest component above ``threshold``.

    Args:
        probability: (H, W) spot probability.
        threshold: Foreground threshold.

    Returns:
        (2,) the centre in the map's pixels; NaN when nothing is foreground.
    """
    fg = (probability > threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n <= 1:
        return np.full(2, np.nan)
    keep = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    ys, xs = np.nonzero(keep)
    wts = probability[ys, xs].astype(np.float64)
    return np.array([np.sum(xs * wts), np.sum(ys * wts)]) / wts.sum()


def spot_pixel(probability: NDArray[np.floating], scale: NDArray[np.floating],
               offset: NDArray[np.floating], threshold: float = 0.5) -> NDArray[np.float64]:
    """The spot of a network-input probability map in the original image's pixels.

    Args:
        probability: (H, W) spot probability on the network input.
        scale: (2,) resize factor of the input (see :func:`~radioguide.sensing.jerry.fit_image`).
        offset: (2,) its padding offset, px.
        threshold: Foreground threshold.

    Returns:
        (2,) (x, y); NaN when nothing is foreground.
    """
    centre = spot_centre(probability, threshold)
    if not np.all(np.isfinite(centre)):
        return centre
    h, w = probability.shape
    return normalised_to_pixels((centre + 0.5) / np.array([w, h]), scale, offset, (h, w))


@torch.no_grad()
def predict_spots(model: nn.Module, dataset: JerrySpotMasks, batch_size: int = 8,
                  device: torch.device | str = "cpu", threshold: float = 0.5,
                  progress: Callable[[int, int], None] | None = None) -> NDArray[np.float64]:
    """Spot centres of every frame, in the original image's pixels (NaN = no spot).

    Args:
        model: A segmenter with ``segment(images) -> (B, k, H, W)`` logits, class 1 the spot.
        dataset: The frames.
        batch_size: Frames per forward pass.
        device: Where to run.
        threshold: Foreground probability threshold.
        progress: Called as ``progress(done, total)``.

    Returns:
        (N, 2) (x, y) per frame of ``dataset``.
    """
    net: Any = model.to(device).eval()  # a segmenter: ``segment``
    frames = dataset.frames_dataset
    n = len(dataset)
    out = np.full((n, 2), np.nan)
    for start in range(0, n, batch_size):
        idx = list(range(start, min(n, start + batch_size)))
        batch = collate_stereo([dataset[i] for i in idx])
        prob = torch.softmax(net.segment(batch.left.to(device)), dim=1)[:, 1].cpu().numpy()
        for k, i in enumerate(idx):
            scale, offset = fit_geometry(frames.frames[i].size, dataset.size, frames.fit)
            out[i] = spot_pixel(prob[k], scale, offset, threshold)
        if progress is not None:
            progress(idx[-1] + 1, n)
    return out


def jerry_spot_dataset(data: DataConfig, size: tuple[int, int], augment: object, seed: int
                       ) -> JerrySpotMasks:
    """The ``jerry_spot`` data kind (see :data:`radioguide.learn.registry.DATA_KINDS`)."""
    return JerrySpotMasks(Path(data.path or ""), data.split, size, fit=data.fit,
                          spot_radius_px=data.spot_radius_px)
