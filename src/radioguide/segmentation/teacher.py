"""Semi-ground truth (thesis ch. 6): tool masks predicted by a separately trained teacher.

SDSNet learns its segmentation from a teacher's masks, not from manual labels: in the thesis
a network pretrained on EndoVis (A. Shvets et al., ICMLA 2018); here a U-Net trained on the
phantom's exact masks, or a user's radioguide segmentation checkpoint. The wrapper replaces the
dataset's masks by the teacher's prediction on the (augmented) left image.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch.utils.data import Dataset

from radioguide.learn.checkpoint import load_model

__all__ = ["SemiGroundTruth"]


class SemiGroundTruth(Dataset):
    """A dataset whose tool masks come from a teacher network.

    Args:
        base: Any stereo dataset of radioguide.
        teacher: A segmentation checkpoint (``unet`` or ``sdsnet``).
        device: Where the teacher runs.
    """

    def __init__(self, base: Dataset, teacher: str | Path, device: str = "cpu") -> None:
        self.base = base
        self.teacher = load_model(teacher, device, kind="segmentation")  # has ``segment``
        self.device = device

    def __len__(self) -> int:
        return len(self.base)  # type: ignore[arg-type]

    @property
    def epoch(self) -> int:
        """The wrapped dataset's epoch (augmentation seed)."""
        return getattr(self.base, "epoch", 0)

    @epoch.setter
    def epoch(self, value: int) -> None:
        self.base.epoch = value  # type: ignore[attr-defined]

    @torch.no_grad()
    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        sample = dict(self.base[index])
        logits = self.teacher.segment(sample["left"][None].to(self.device))
        sample["mask"] = (logits.argmax(dim=1) > 0).float().cpu()
        sample["has_mask"] = torch.tensor(True)
        sample.pop("mask_right", None)
        return sample
