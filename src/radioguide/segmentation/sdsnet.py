"""SDSNet: simultaneous depth estimation and tool segmentation (thesis ch. 6).

One ResNet50 encoder is shared by two branches:

- depth: the five-block disparity decoder of :mod:`radioguide.learn.networks` (four sigmoid
  scales, left disparity), the sigmoid taken as a bounded depth ``1 / (p s + q)`` whose disparity
  ``f b / D`` rebuilds the left view from the right one; loss
  ``C_dp = sum_s (C_ap + alpha_ds C_ds)`` with alpha_ds = 0.001, at full resolution;
- segmentation: five convolutions (ELU) and three up-samplings from the encoder's last feature
  map (x4, x4, x2) to ``k = 2`` class logits at full resolution; with ``fusion`` the third
  convolution's output is concatenated with the depth decoder's fourth block (1/2 resolution)
  before the fourth convolution; loss pixel-wise cross-entropy against (semi-)ground truth.

Multi-task loss ``alpha_dp C_dp + alpha_sg C_sg`` (10 and 1). Variants of thesis Tables 6.1-6.3:
``fusion`` (SDSNet), ``no_fusion`` (both branches, no concatenation), ``seg_only`` (the encoder
and the segmentation branch, no depth loss).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional

from radioguide.errors import ConfigError, DataError
from radioguide.learn.batch import StereoBatch
from radioguide.learn.method import BoundedDepth, LossTerms
from radioguide.learn.networks import DepthNet
from radioguide.learn.photometric import appearance_loss, smoothness_loss, warp_horizontal
from radioguide.segmentation.unet import mask_loss

__all__ = ["SDSNet", "SDSNetConfig", "SegmentationBranch", "VARIANTS"]

VARIANTS = ("fusion", "no_fusion", "seg_only")
_FUSED_BLOCK = 2  # the decoder's block outputs run 1/8, 1/4, 1/2, 1: index 2 is the 4th block


@dataclass(frozen=True)
class SDSNetConfig:
    """SDSNet's settings (thesis ch. 6 defaults; depth bounds in mm)."""

    encoder: str = "resnet50"
    variant: str = "fusion"
    classes: int = 2
    alpha_dp: float = 10.0
    alpha_sg: float = 1.0
    alpha_ds: float = 0.001
    min_depth_mm: float = 30.0
    max_depth_mm: float = 300.0
    weights_path: str | None = None

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown SDSNet variant {self.variant!r}; choose from "
                              f"{list(VARIANTS)}")
        if self.classes < 2:
            raise ConfigError(f"classes must be at least 2, got {self.classes}")


class SegmentationBranch(nn.Module):
    """Five convolutions and three up-samplings; optional fusion with depth features.

    Args:
        in_channels: Channels of the encoder's last feature map (2048 for ResNet50).
        classes: Output classes.
        fused_channels: Channels of the depth features concatenated after the third
            convolution (0: no fusion).
    """

    def __init__(self, in_channels: int, classes: int, fused_channels: int = 0) -> None:
        super().__init__()

        def conv(cin: int, cout: int) -> nn.Sequential:
            return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.ELU(inplace=True))

        self.conv1 = conv(in_channels, 256)
        self.conv2 = conv(256, 128)
        self.conv3 = conv(128, 64)
        self.conv4 = conv(64 + fused_channels, 32)
        self.conv5 = nn.Conv2d(32, classes, 3, padding=1)
        self.fused_channels = fused_channels

    def forward(self, features: torch.Tensor, fused: torch.Tensor | None = None,
                size: tuple[int, int] | None = None) -> torch.Tensor:
        """Logits at ``size`` (default: 32x the feature map) from the 1/32 features."""
        y = self.conv1(features)
        y = functional.interpolate(y, scale_factor=4.0, mode="bilinear", align_corners=False)
        y = self.conv2(y)
        y = functional.interpolate(y, scale_factor=4.0, mode="bilinear", align_corners=False)
        y = self.conv3(y)
        if self.fused_channels:
            assert fused is not None
            if fused.shape[-2:] != y.shape[-2:]:
                y = functional.interpolate(y, size=fused.shape[-2:], mode="bilinear",
                                           align_corners=False)
            y = torch.cat([y, fused], dim=1)
        y = self.conv4(y)
        out_size = size or (features.shape[-2] * 32, features.shape[-1] * 32)
        y = functional.interpolate(y, size=out_size, mode="bilinear", align_corners=False)
        return self.conv5(y)


class SDSNet(BoundedDepth):
    """Shared encoder, depth branch, segmentation branch with feature fusion."""

    name = "sdsnet"

    def __init__(self, config: SDSNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or SDSNetConfig()
        c = self.config
        self.net = DepthNet(c.encoder, 3, weights_path=c.weights_path, out_channels=1)
        if c.variant == "seg_only":  # the encoder alone: no depth decoder to carry or sync
            self.net.decoder = nn.Identity()  # type: ignore[assignment]
        fused = (self.net.decoder.decoder_channels[1] if c.variant == "fusion" else 0)
        self.segmentation = SegmentationBranch(self.net.encoder.channels[-1], c.classes, fused)

    def forward_all(self, x: torch.Tensor) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Sigmoid disparities at four scales (empty for ``seg_only``) and class logits."""
        feats = self.net.encoder(x)
        size = (x.shape[-2], x.shape[-1])
        if self.config.variant == "seg_only":
            return [], self.segmentation(feats[-1], size=size)
        outs = self.net.decoder(feats, return_features=True)
        disparities, blocks = outs[:4], outs[4:]
        fused = blocks[_FUSED_BLOCK] if self.config.variant == "fusion" else None
        return disparities, self.segmentation(feats[-1], fused, size)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Sigmoid disparities at four scales (the depth interface).

        Raises:
            DataError: For the ``seg_only`` variant, which has no depth branch.
        """
        if self.config.variant == "seg_only":
            raise DataError("this SDSNet is the segmentation-only variant: it gives no depth")
        return self.forward_all(x)[0]

    def segment(self, left: torch.Tensor) -> torch.Tensor:
        """(B, k, H, W) class logits of the left images."""
        return self.forward_all(left)[1]

    def loss(self, batch: StereoBatch, generator: torch.Generator | None = None) -> LossTerms:
        """``alpha_dp C_dp + alpha_sg C_sg``."""
        c = self.config
        disparities, logits = self.forward_all(batch.left)
        sg = mask_loss(logits, batch)
        dp = batch.left.new_zeros(())
        parts = {"appearance": 0.0, "smoothness": 0.0}
        size = (batch.left.shape[-2], batch.left.shape[-1])
        for s in disparities:
            s_l = s[:, :1]
            if s_l.shape[-2:] != size:
                s_l = functional.interpolate(s_l, size=size, mode="bilinear",
                                             align_corners=False)
            d_l = self.disparity_px(s_l, batch.focal_px, batch.baseline_mm)
            ap = appearance_loss(warp_horizontal(batch.right, d_l, -1.0), batch.left).mean()
            ds = smoothness_loss(s_l, batch.left)
            dp = dp + ap + c.alpha_ds * ds
            parts["appearance"] += float(ap.detach())
            parts["smoothness"] += float(ds.detach())
        total = c.alpha_dp * dp + c.alpha_sg * sg
        parts.update({"depth": float(dp.detach()), "segmentation": float(sg.detach()),
                      "total": float(total.detach())})
        return LossTerms(total, parts)
