"""What every training dataset shares: samples at the training size, and augmentation.

:func:`make_sample` turns a rectified RGB pair (with optional depth and tool masks) into a
sample with the :class:`~radioguide.learn.batch.StereoBatch` fields at the training size, the
intrinsics scaled to match; :class:`StereoDataset` is the base of the stereo datasets (a
subclass gives :meth:`StereoDataset.raw` and, optionally, :meth:`StereoDataset.masks`);
:class:`StereoAugment` is the thesis's augmentation.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch.utils.data import Dataset

from radioguide.errors import ConfigError, DataError

__all__ = ["IMAGE_SUFFIXES", "ColourJitter", "StereoAugment", "StereoDataset", "make_sample"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def make_sample(left: NDArray[np.uint8], right: NDArray[np.uint8], K: NDArray[np.float64],
                baseline_mm: float, depth: NDArray[np.floating] | None,
                size: tuple[int, int], masks: tuple[NDArray | None, NDArray | None] = (None, None)
                ) -> dict[str, torch.Tensor]:
    """A training sample at ``size`` = (H, W) from a rectified RGB pair.

    Args:
        left: (H0, W0, 3) uint8 RGB.
        right: (H0, W0, 3) uint8 RGB.
        K: (3, 3) rectified left intrinsics at (H0, W0).
        baseline_mm: Baseline, mm.
        depth: Optional (H0, W0) left z (mm, 0 or NaN unknown).
        size: Output (H, W).
        masks: Optional (H0, W0) left and right tool masks (non-zero on instruments); the
            right one lets a flipped pair keep its mask.

    Raises:
        DataError: On images or masks of different sizes, or images without three channels.
    """
    for name, im in (("left", left), ("right", right)):
        if im.ndim != 3 or im.shape[2] != 3:
            raise DataError(f"the {name} image must be H x W x 3 RGB, got shape {im.shape}")
    if left.shape != right.shape:
        raise DataError(f"left {left.shape[:2]} and right {right.shape[:2]} images differ in size")
    h0, w0 = left.shape[:2]
    h, w = size
    sx, sy = w / w0, h / h0
    Ks = np.asarray(K, dtype=np.float64).copy()
    Ks[0] *= sx
    Ks[1] *= sy
    Ks[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    Ks[1, 2] = (K[1, 2] + 0.5) * sy - 0.5

    def image(im: NDArray[np.uint8]) -> torch.Tensor:
        r = cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) if (h, w) != (h0, w0) else im
        return torch.from_numpy(np.ascontiguousarray(r)).permute(2, 0, 1).float() / 255.0

    if depth is not None:
        d = np.nan_to_num(np.asarray(depth, dtype=np.float32), nan=0.0)
        if d.shape != (h0, w0):
            raise DataError(f"depth {d.shape} and image {(h0, w0)} differ in size")
        d = cv2.resize(d, (w, h), interpolation=cv2.INTER_NEAREST)
    def mask(m: NDArray | None, name: str) -> torch.Tensor:
        if m is None:
            return torch.zeros(1, h, w)
        if m.shape[:2] != (h0, w0):
            raise DataError(f"{name} mask {m.shape[:2]} and image {(h0, w0)} differ in size")
        r = cv2.resize((np.asarray(m) > 0).astype(np.uint8), (w, h),
                       interpolation=cv2.INTER_NEAREST)
        return torch.from_numpy(r).float()[None]

    sample = {"left": image(left), "right": image(right),
              "K": torch.from_numpy(Ks).float(),
              "baseline_mm": torch.tensor(float(baseline_mm)),
              "depth": torch.from_numpy(d)[None] if depth is not None else torch.zeros(1, h, w),
              "has_depth": torch.tensor(depth is not None),
              "mask": mask(masks[0], "left"), "has_mask": torch.tensor(masks[0] is not None)}
    if masks[1] is not None:
        sample["mask_right"] = mask(masks[1], "right")
    return sample


@dataclass(frozen=True)
class ColourJitter:
    """Colour augmentation applied identically to both views (Monodepth's ranges)."""

    gamma: tuple[float, float] = (0.8, 1.2)
    brightness: tuple[float, float] = (0.8, 1.2)
    colour: tuple[float, float] = (0.8, 1.2)


class StereoAugment:
    """Thesis augmentation: 50 % horizontal flips with the stereo pair swapped, colour jitter.

    A flipped pair is again a rectified pair (the flipped right image becomes the left one);
    its left ground truth is unknown, so ``has_depth`` becomes False, and so does ``has_mask``
    unless the sample carries the right view's mask.
    """

    def __init__(self, flip_probability: float = 0.5, jitter: ColourJitter | None = None,
                 jitter_probability: float = 0.5) -> None:
        self.flip_probability = flip_probability
        self.jitter = jitter or ColourJitter()
        self.jitter_probability = jitter_probability

    def __call__(self, sample: dict[str, torch.Tensor], rng: np.random.Generator
                 ) -> dict[str, torch.Tensor]:
        """The augmented sample (a new dict; the input is not modified)."""
        out = dict(sample)
        if rng.random() < self.flip_probability:
            w = out["left"].shape[-1]
            out["left"], out["right"] = out["right"].flip(-1), out["left"].flip(-1)
            K = out["K"].clone()
            K[0, 2] = (w - 1) - K[0, 2]
            out["K"] = K
            out["depth"] = torch.zeros_like(out["depth"])
            out["has_depth"] = torch.tensor(False)
            if "mask_right" in out:  # the new left view is the mirrored right one
                out["mask"], out["mask_right"] = (out["mask_right"].flip(-1),
                                                  out["mask"].flip(-1))
            else:
                out["mask"] = torch.zeros_like(out["mask"])
                out["has_mask"] = torch.tensor(False)
        if rng.random() < self.jitter_probability:
            j = self.jitter
            g = rng.uniform(*j.gamma)
            gain = rng.uniform(*j.brightness) * torch.tensor(rng.uniform(*j.colour, size=3),
                                                             dtype=torch.float32)
            for key in ("left", "right"):
                out[key] = (out[key] ** g * gain.view(3, 1, 1)).clamp(0.0, 1.0)
        return out


class StereoDataset(Dataset):
    """Shared resizing and augmentation; subclasses implement :meth:`raw`."""

    def __init__(self, size: tuple[int, int], augment: StereoAugment | None, seed: int) -> None:
        if size[0] % 32 or size[1] % 32:
            raise ConfigError(f"training size {size[1]} x {size[0]} must be multiples of 32")
        self.size = size
        self.augment = augment
        self.seed = seed
        self.epoch = 0

    def raw(self, index: int) -> tuple[NDArray, NDArray, NDArray, float, NDArray | None]:
        """Rectified left, right, K, baseline and optional depth of one frame."""
        raise NotImplementedError

    def masks(self, index: int) -> tuple[NDArray | None, NDArray | None]:
        """Left and right tool masks of one frame (None where the dataset has none)."""
        return None, None

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        sample = make_sample(*self.raw(index), size=self.size, masks=self.masks(index))
        if self.augment is not None:
            rng = np.random.default_rng([self.seed, self.epoch, index])
            sample = self.augment(sample, rng)
        return sample
