"""A plain U-Net tool segmenter: SDSNet's teacher and the baseline of thesis Table 6.2.

After O. Ronneberger, P. Fischer and T. Brox, MICCAI 2015. Four down-sampling levels of two
3 x 3 conv + batch norm + ReLU, transposed-convolution up-sampling with skip concatenation,
``k`` logits per pixel; trained with pixel-wise cross-entropy on the samples that carry a mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional

from radioguide.errors import DataError
from radioguide.learn.batch import StereoBatch
from radioguide.learn.method import LossTerms

__all__ = ["UNet", "UNetConfig", "mask_loss"]


@dataclass(frozen=True)
class UNetConfig:
    """U-Net size."""

    base_channels: int = 16
    levels: int = 4
    classes: int = 2


def _double_conv(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True), nn.Conv2d(cout, cout, 3, padding=1, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def mask_loss(logits: torch.Tensor, batch: StereoBatch) -> torch.Tensor:
    """Mean pixel-wise cross-entropy over the samples that carry a mask (0 if none do)."""
    keep = batch.has_mask
    if not bool(keep.any()):
        return logits.sum() * 0.0
    target = batch.mask[keep, 0].long()
    return functional.cross_entropy(logits[keep], target)


class UNet(nn.Module):
    """``forward((B, 3, H, W) in [0, 1]) -> (B, k, H, W)`` logits; H, W multiples of 2^levels."""

    name = "unet"
    in_channels = 3

    def __init__(self, config: UNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or UNetConfig()
        c = self.config.base_channels
        chans = [c * 2 ** i for i in range(self.config.levels + 1)]
        self.down = nn.ModuleList([_double_conv(3, chans[0])] + [
            _double_conv(chans[i], chans[i + 1]) for i in range(self.config.levels)])
        self.up = nn.ModuleList([nn.ConvTranspose2d(chans[i + 1], chans[i], 2, 2)
                                 for i in reversed(range(self.config.levels))])
        self.merge = nn.ModuleList([_double_conv(2 * chans[i], chans[i])
                                    for i in reversed(range(self.config.levels))])
        self.head = nn.Conv2d(chans[0], self.config.classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Per-pixel class logits."""
        step = 2 ** self.config.levels
        if x.shape[-1] % step or x.shape[-2] % step:
            raise DataError(f"image size {x.shape[-1]} x {x.shape[-2]} is not a multiple of "
                            f"{step}")
        skips = []
        y = x
        for i, block in enumerate(self.down):
            y = block(y if i == 0 else functional.max_pool2d(y, 2))
            skips.append(y)
        for up, merge, skip in zip(self.up, self.merge, reversed(skips[:-1]), strict=True):
            y = merge(torch.cat([up(y), skip], dim=1))
        return self.head(y)

    def segment(self, left: torch.Tensor) -> torch.Tensor:
        """(B, k, H, W) logits of the left images."""
        return self(left)

    def loss(self, batch: StereoBatch, generator: torch.Generator | None = None) -> LossTerms:
        """Cross-entropy on the left images' masks."""
        ce = mask_loss(self(batch.left), batch)
        return LossTerms(ce, {"segmentation": float(ce.detach()), "total": float(ce.detach())})
