"""The interface every trainable method has, and the depth methods' shared base classes.

A method is an ``nn.Module`` with a ``name``, a ``config`` dataclass and
``loss(batch, generator) -> LossTerms``; :mod:`radioguide.learn.trainer` trains any such module.
A method with an adversary (SADepth's discriminator) also has ``adversary`` (the module the
second optimiser updates) and ``adversary_loss(batch, reconstructions)``.

:class:`SelfSupervisedDepth` is the depth methods' interface (sigmoid disparities at four
scales, depth from them); :class:`BoundedDepth` is the one whose sigmoid is a bounded depth
(SADepth, SDSNet).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from torch import nn
from torch.nn import functional

from radioguide.learn.batch import StereoBatch
from radioguide.learn.convert import sigmoid_to_depth
from radioguide.learn.networks import DepthNet

__all__ = ["BoundedDepth", "LossTerms", "SelfSupervisedDepth", "full_resolution"]


@dataclass
class LossTerms:
    """A loss and its parts (the parts as floats for logging)."""

    total: torch.Tensor
    parts: dict[str, float] = field(default_factory=dict)
    reconstructions: list[torch.Tensor] = field(default_factory=list)


def full_resolution(s: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``s`` (B, C, h, w) bilinearly up-sampled to ``size`` = (H, W) (as it is if it fits)."""
    if s.shape[-2:] == size:
        return s
    return functional.interpolate(s, size=size, mode="bilinear", align_corners=False)


class SelfSupervisedDepth(nn.Module):
    """Common interface of the stereo-trained depth methods."""

    name = "base"
    in_channels = 3
    net: DepthNet
    config: Any  # the method's settings (a dataclass of its own; BoundedDepth's has a range)

    def network_input(self, left: torch.Tensor, right: torch.Tensor | None) -> torch.Tensor:
        """The tensor the network takes: the left image (mono) or both stacked."""
        return left

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Sigmoid disparities at four scales (finest first), channels (left, right)."""
        return self.net(x)

    def disparity_px(self, s: torch.Tensor, focal_px: torch.Tensor, baseline_mm: torch.Tensor
                     ) -> torch.Tensor:
        """Disparity in pixels of the sigmoid map's own width."""
        raise NotImplementedError

    def depth_from_sigmoid(self, s: torch.Tensor, focal_px: torch.Tensor,
                           baseline_mm: torch.Tensor) -> torch.Tensor:
        """Depth (mm) of a sigmoid map on its own grid."""
        d = self.disparity_px(s, focal_px, baseline_mm).clamp_min(1e-3)
        return focal_px.view(-1, 1, 1, 1) * baseline_mm.view(-1, 1, 1, 1) / d

    def predict_depth(self, left: torch.Tensor, right: torch.Tensor | None,
                      focal_px: torch.Tensor, baseline_mm: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) left depth in mm at the input resolution."""
        s = self(self.network_input(left, right))[0][:, :1]
        return self.depth_from_sigmoid(s, focal_px, baseline_mm)

    def loss(self, batch: StereoBatch, generator: torch.Generator | None = None) -> LossTerms:
        """The method's training loss on a batch."""
        raise NotImplementedError

    def _pyramid(self, batch: StereoBatch) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Full-resolution (left, right) sigmoid maps of the four scales."""
        size = (batch.left.shape[-2], batch.left.shape[-1])
        outs = self(self.network_input(batch.left, batch.right))
        return [(full_resolution(o[:, :1], size), full_resolution(o[:, 1:2], size)) for o in outs]


class BoundedDepth(SelfSupervisedDepth):
    """A method whose sigmoid is a bounded depth ``1 / (a s + b)`` (SADepth, SDSNet).

    Its config carries ``min_depth_mm`` and ``max_depth_mm``.
    """

    def depth_from_sigmoid(self, s: torch.Tensor, focal_px: torch.Tensor,
                           baseline_mm: torch.Tensor) -> torch.Tensor:
        """``1 / (a s + b)``, bounded to [min_depth_mm, max_depth_mm]."""
        return sigmoid_to_depth(s, self.config.min_depth_mm, self.config.max_depth_mm)

    def disparity_px(self, s: torch.Tensor, focal_px: torch.Tensor, baseline_mm: torch.Tensor
                     ) -> torch.Tensor:
        """``f b / D`` of the bounded depth."""
        depth = self.depth_from_sigmoid(s, focal_px, baseline_mm)
        return focal_px.view(-1, 1, 1, 1) * baseline_mm.view(-1, 1, 1, 1) / depth
