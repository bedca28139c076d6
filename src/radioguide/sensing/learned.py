"""Learned sensing-area regression from RGB and probe-axis points (thesis ch. 7), built right.

- Image branch: a ResNet (torchvision) or ViT (timm), ``pretrained=False``, on the left image
  (mono: the camera the labels belong to) or both stacked (stereo, 6 channels), pooled to a
  feature vector.
- Point branch: an MLP on the flattened ordered points, or an LSTM over the sequence of points
  (``batch_first``: one sequence per sample, not the batch as a sequence), or none.
- Head: the concatenation regresses the point in normalised (x, y) in [0, 1]; or, beyond the
  thesis, the axis-constrained head predicts only how far past the tip the point lies along the
  projected axis (it must lie on that line).
- Loss: MSE on normalised coordinates; pixels are only computed outside.

Published-code defects avoided (issue 8): the LSTM sees one sequence per sample; points and
labels are both (x, y); the mono model takes camera0, whose labels they are; R^2 takes the true
values first; images are resized or padded, never cropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torchvision
from torch import nn
from torch.nn import functional

from radioguide.errors import ConfigError
from radioguide.learn.method import LossTerms

__all__ = ["BACKBONES", "HEADS", "POINT_BRANCHES", "SensingAreaNet", "SensingBatch",
           "SensingNetConfig", "collate_sensing"]

BACKBONES = ("resnet18", "resnet50", "vit_tiny", "vit_small")
POINT_BRANCHES = ("mlp", "lstm", "none")
HEADS = ("direct", "axis")
_VIT = {"vit_tiny": "vit_tiny_patch16_224", "vit_small": "vit_small_patch16_224"}


@dataclass
class SensingBatch:
    """Images, ordered axis points and targets (normalised (x, y) of the network input)."""

    image: torch.Tensor
    points: torch.Tensor
    target: torch.Tensor
    target_px: torch.Tensor
    scale: torch.Tensor
    offset: torch.Tensor

    def to(self, device: torch.device | str) -> SensingBatch:
        """The batch on ``device``."""
        return SensingBatch(*(getattr(self, k).to(device) for k in
                              ("image", "points", "target", "target_px", "scale", "offset")))


def collate_sensing(samples: list[dict[str, torch.Tensor]]) -> SensingBatch:
    """Stack :class:`~radioguide.sensing.jerry.JerryDataset` samples."""
    return SensingBatch(*(torch.stack([s[k] for s in samples]) for k in
                          ("image", "points", "target", "target_px", "scale", "offset")))


@dataclass(frozen=True)
class SensingNetConfig:
    """One of the thesis's configurations (Tables 7.2-7.3), plus the axis head."""

    backbone: str = "resnet50"
    points: str = "mlp"
    head: str = "direct"
    stereo: bool = False
    n_points: int = 50
    height: int = 224
    width: int = 224
    hidden: tuple[int, ...] = field(default=(256, 128))

    def __post_init__(self) -> None:
        for name, value, allowed in (("backbone", self.backbone, BACKBONES),
                                     ("points", self.points, POINT_BRANCHES),
                                     ("head", self.head, HEADS)):
            if value not in allowed:
                raise ConfigError(f"unknown {name} {value!r}; choose from {list(allowed)}")
        if self.head == "axis" and self.points == "none":
            raise ConfigError("the axis-constrained head needs the axis points")


def _image_branch(cfg: SensingNetConfig) -> tuple[nn.Module, int]:
    channels = 6 if cfg.stereo else 3
    if cfg.backbone.startswith("vit"):
        import timm

        net = timm.create_model(_VIT[cfg.backbone], pretrained=False, num_classes=0,
                                img_size=(cfg.height, cfg.width), in_chans=channels)
        return net, int(getattr(net, "num_features"))  # noqa: B009 (timm's attribute)
    net = getattr(torchvision.models, cfg.backbone)(weights=None)
    if channels != 3:
        net.conv1 = nn.Conv2d(channels, 64, 7, 2, 3, bias=False)
    width = net.fc.in_features
    net.fc = nn.Identity()
    return net, width


class SensingAreaNet(nn.Module):
    """``forward(images (B, C, H, W), points (B, n, 2)) -> (B, 2)`` normalised (x, y)."""

    name = "sensing"
    collate = staticmethod(collate_sensing)

    def __init__(self, config: SensingNetConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or SensingNetConfig()
        self.image_branch, feat = _image_branch(c)
        if c.points == "mlp":
            self.point_branch: nn.Module | None = nn.Sequential(
                nn.Linear(2 * c.n_points, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU())
            feat += 128
        elif c.points == "lstm":
            self.point_branch = nn.LSTM(2, 128, num_layers=1, batch_first=True)
            feat += 128
        else:
            self.point_branch = None
        layers: list[nn.Module] = []
        for h in c.hidden:
            layers += [nn.Linear(feat, h), nn.ReLU()]
            feat = h
        layers.append(nn.Linear(feat, 1 if c.head == "axis" else 2))
        self.regressor = nn.Sequential(*layers)

    def forward(self, images: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """The sensing point in normalised input coordinates."""
        feats = [self.image_branch((images - 0.45) / 0.225)]
        if isinstance(self.point_branch, nn.LSTM):
            _, (h, _) = self.point_branch(points)  # (B, n, 2): one sequence per sample
            feats.append(h[-1])
        elif self.point_branch is not None:
            feats.append(self.point_branch(points.flatten(1)))
        out = self.regressor(torch.cat(feats, dim=1))
        if self.config.head == "direct":
            return out
        back, tip = points[:, 0], points[:, -1]
        direction = functional.normalize(tip - back, dim=1)
        return tip + functional.softplus(out) * direction  # on the axis, past the tip

    def loss(self, batch: SensingBatch, generator: torch.Generator | None = None) -> LossTerms:
        """MSE on normalised coordinates."""
        mse = functional.mse_loss(self(batch.image, batch.points), batch.target)
        return LossTerms(mse, {"mse": float(mse.detach()), "total": float(mse.detach())})
