"""A batch of rectified stereo pairs, as every depth loader yields and every method takes."""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

__all__ = ["StereoBatch", "collate_stereo"]


@dataclass
class StereoBatch:
    """Rectified stereo pairs with their calibration.

    Attributes:
        left: (B, 3, H, W) left images, RGB in [0, 1].
        right: (B, 3, H, W) right images.
        K: (B, 3, 3) intrinsics of the rectified left camera on this grid (px).
        baseline_mm: (B,) stereo baseline, mm (the right camera sits at +x).
        depth: (B, 1, H, W) left ground-truth z in mm, 0 where unknown (zeros if none).
        has_depth: (B,) bool, whether the sample carries ground truth.
        mask: (B, 1, H, W) left tool mask, 1 on instruments (zeros if none).
        has_mask: (B,) bool, whether the sample carries a tool mask.
    """

    left: torch.Tensor
    right: torch.Tensor
    K: torch.Tensor
    baseline_mm: torch.Tensor
    depth: torch.Tensor
    has_depth: torch.Tensor
    mask: torch.Tensor
    has_mask: torch.Tensor

    @property
    def focal_px(self) -> torch.Tensor:
        """(B,) focal length of the rectified pair, px."""
        return self.K[:, 0, 0]

    @property
    def T_left_right(self) -> torch.Tensor:
        """(B, 4, 4) right-camera-to-left-camera transform of the rectified rig."""
        b = self.left.shape[0]
        T = torch.eye(4, dtype=self.left.dtype, device=self.left.device).repeat(b, 1, 1)
        T[:, 0, 3] = self.baseline_mm.to(self.left.dtype)
        return T

    def to(self, device: torch.device | str) -> StereoBatch:
        """The batch on ``device``."""
        return StereoBatch(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})


def collate_stereo(samples: list[dict[str, torch.Tensor]]) -> StereoBatch:
    """Stack loader samples (dicts with the :class:`StereoBatch` field names) into a batch."""
    return StereoBatch(**{f.name: torch.stack([s[f.name] for s in samples])
                          for f in fields(StereoBatch)})
