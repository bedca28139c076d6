"""SADepth (thesis ch. 4) and M3Depth (thesis ch. 5): networks with their training losses.

Both map images to sigmoid disparities at four scales (:class:`~radioguide.learn.networks.
DepthNet`); the losses are computed at full resolution (lower scales are up-sampled first,
Godard et al., ICCV 2019) and averaged over the ``m = 4`` scales.

- :class:`M3Depth`: the left image in; the disparity is ``d_max * sigmoid`` px with
  ``d_max = f b / min_depth_mm``, the rig's disparity at the nearest depth (Monodepth1 bounds it
  by ``0.3 W``, which suits street scenes; set ``max_disparity`` to get that), depth
  ``f b / d``. Loss ``1.0 L_ap + 0.5 L_ds + 1.0 L_lr + 0.001 L_gc`` on both views, the 3D
  term the ICP residual between the blind-masked left and right clouds; the switches
  ``use_3d_loss`` and ``use_blind_mask`` give the ablations of thesis Table 5.3 (both off:
  Monodepth1).
- :class:`SADepth`: the stacked stereo pair in (6 channels); the sigmoid is a bounded depth
  ``1 / (a s + b)``, its disparity ``f b / D``. Generator loss
  ``1/m sum_s [alpha (L_rec^l + L_rec^r) + beta (L_gan^l + L_gan^r)]`` with
  ``L_rec = L_ap + alpha_ds L_ds``; a discriminator (:class:`Discriminator`) tells input views
  from reconstructed ones (the ``GAN`` equation, binary cross-entropy).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional

from radioguide.depth.geometric import backproject, blind_mask, icp_loss
from radioguide.errors import DataError
from radioguide.learn.batch import StereoBatch
from radioguide.learn.method import BoundedDepth, LossTerms, SelfSupervisedDepth
from radioguide.learn.networks import DepthNet
from radioguide.learn.photometric import appearance_loss, smoothness_loss, warp_horizontal

__all__ = ["Discriminator", "M3Depth", "M3DepthConfig", "SADepth", "SADepthConfig"]


@dataclass(frozen=True)
class M3DepthConfig:
    """M3Depth's settings (thesis ch. 5 defaults)."""

    encoder: str = "resnet18"
    use_3d_loss: bool = True
    use_blind_mask: bool = True
    w_appearance: float = 1.0
    w_smoothness: float = 0.5
    w_lr: float = 1.0
    w_geometric: float = 0.001
    icp_points: int = 1000
    min_depth_mm: float = 30.0
    max_disparity: float | None = None
    max_depth_mm: float = 300.0
    weights_path: str | None = None


@dataclass(frozen=True)
class SADepthConfig:
    """SADepth's settings (thesis ch. 4 defaults; depth bounds in mm)."""

    encoder: str = "resnet18"
    alpha: float = 0.5
    beta: float = 0.5
    alpha_ds: float = 0.001
    min_depth_mm: float = 30.0
    max_depth_mm: float = 300.0
    weights_path: str | None = None


def _masked_mean(values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    if mask is None:
        return values.mean()
    return (values * mask).sum() / mask.sum().clamp_min(1.0)


class M3Depth(SelfSupervisedDepth):
    """Monocular inference, stereo training, 3D geometric consistency and blind masking."""

    name = "m3depth"

    def __init__(self, config: M3DepthConfig | None = None) -> None:
        super().__init__()
        self.config = config or M3DepthConfig()
        self.net = DepthNet(self.config.encoder, 3, extra_head=True,
                            weights_path=self.config.weights_path)

    def disparity_px(self, s: torch.Tensor, focal_px: torch.Tensor, baseline_mm: torch.Tensor
                     ) -> torch.Tensor:
        """``s f b / min_depth_mm``, or ``s max_disparity W`` (Monodepth1) when that is set."""
        if self.config.max_disparity is not None:
            return s * (self.config.max_disparity * s.shape[-1])
        return s * (focal_px * baseline_mm / self.config.min_depth_mm).view(-1, 1, 1, 1)

    def loss(self, batch: StereoBatch, generator: torch.Generator | None = None) -> LossTerms:
        """``1.0 L_ap + 0.5 L_ds + 1.0 L_lr`` per scale (both views) ``+ 0.001 L_gc``."""
        c = self.config
        w = batch.left.shape[-1]
        parts = {"appearance": 0.0, "smoothness": 0.0, "lr": 0.0, "geometric": 0.0}
        total = batch.left.new_zeros(())
        scales = self._pyramid(batch)
        for s_l, s_r in scales:
            d_l = self.disparity_px(s_l, batch.focal_px, batch.baseline_mm)
            d_r = self.disparity_px(s_r, batch.focal_px, batch.baseline_mm)
            m_l = blind_mask(d_l, -1.0) if c.use_blind_mask else None
            m_r = blind_mask(d_r, +1.0) if c.use_blind_mask else None
            rec_l = warp_horizontal(batch.right, d_l, -1.0)
            rec_r = warp_horizontal(batch.left, d_r, +1.0)
            ap = (_masked_mean(appearance_loss(rec_l, batch.left), m_l)
                  + _masked_mean(appearance_loss(rec_r, batch.right), m_r))
            f_l, f_r = d_l / w, d_r / w  # Monodepth1 works on disparity as a width fraction
            ds = (smoothness_loss(f_l, batch.left, mean_normalise=False)
                  + smoothness_loss(f_r, batch.right, mean_normalise=False))
            lr = ((f_l - warp_horizontal(f_r, d_l, -1.0)).abs().mean()
                  + (f_r - warp_horizontal(f_l, d_r, +1.0)).abs().mean())
            total = total + (c.w_appearance * ap + c.w_smoothness * ds + c.w_lr * lr) / len(scales)
            for key, v in (("appearance", ap), ("smoothness", ds), ("lr", lr)):
                parts[key] += float(v.detach()) / len(scales)
        if c.use_3d_loss:
            gc = self._geometric(batch, scales[0], generator)
            total = total + c.w_geometric * gc
            parts["geometric"] = float(gc.detach())
        parts["total"] = float(total.detach())
        return LossTerms(total, parts)

    def _geometric(self, batch: StereoBatch, finest: tuple[torch.Tensor, torch.Tensor],
                   generator: torch.Generator | None) -> torch.Tensor:
        s_l, s_r = finest
        f, b = batch.focal_px, batch.baseline_mm
        d_l, d_r = self.disparity_px(s_l, f, b), self.disparity_px(s_r, f, b)
        z_l = self.depth_from_sigmoid(s_l, f, b).clamp_max(self.config.max_depth_mm)
        z_r = self.depth_from_sigmoid(s_r, f, b).clamp_max(self.config.max_depth_mm)
        n = s_l.shape[0]
        ones = torch.ones_like(d_l, dtype=torch.bool)
        v_l = (blind_mask(d_l, -1.0) > 0) if self.config.use_blind_mask else ones
        v_r = (blind_mask(d_r, +1.0) > 0) if self.config.use_blind_mask else ones
        return icp_loss(backproject(z_l, batch.K), backproject(z_r, batch.K),
                        v_l.reshape(n, -1), v_r.reshape(n, -1), batch.T_left_right,
                        self.config.icp_points, generator=generator)


class Discriminator(nn.Module):
    """SADepth's discriminator: conv / batch norm / LeakyReLU blocks to one logit per image.

    ``forward((B, 3, H, W) in [0, 1]) -> (B,)`` logits (real > 0).
    """

    def __init__(self, channels: tuple[int, ...] = (32, 64, 128, 256)) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        cin = 3
        for i, c in enumerate(channels):
            layers.append(nn.Conv2d(cin, c, 4, 2, 1, bias=i == 0))
            if i > 0:
                layers.append(nn.BatchNorm2d(c))
            layers.append(nn.LeakyReLU(0.2, inplace=True))
            cin = c
        layers.append(nn.Conv2d(cin, 1, 3, 1, 1))
        self.body = nn.Sequential(*layers)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """One logit per image."""
        return self.body(image * 2.0 - 1.0).mean(dim=(1, 2, 3))


class SADepth(BoundedDepth):
    """Stereo input, left and right disparities, reprojection sampler and adversarial loss."""

    name = "sadepth"
    in_channels = 6

    def __init__(self, config: SADepthConfig | None = None) -> None:
        super().__init__()
        self.config = config or SADepthConfig()
        self.net = DepthNet(self.config.encoder, 6, weights_path=self.config.weights_path)
        self.discriminator = Discriminator()

    def network_input(self, left: torch.Tensor, right: torch.Tensor | None) -> torch.Tensor:
        """Left and right stacked into six channels."""
        if right is None:
            raise DataError("SADepth needs the right image too (a stereo pair)")
        return torch.cat([left, right], dim=1)

    def loss(self, batch: StereoBatch, generator: torch.Generator | None = None) -> LossTerms:
        """The generator's joint loss (the discriminator is held fixed)."""
        c = self.config
        parts = {"appearance": 0.0, "smoothness": 0.0, "adversarial": 0.0}
        total = batch.left.new_zeros(())
        scales = self._pyramid(batch)
        recons: list[torch.Tensor] = []
        for s_l, s_r in scales:
            d_l = self.disparity_px(s_l, batch.focal_px, batch.baseline_mm)
            d_r = self.disparity_px(s_r, batch.focal_px, batch.baseline_mm)
            rec_l = warp_horizontal(batch.right, d_l, -1.0)
            rec_r = warp_horizontal(batch.left, d_r, +1.0)
            ap = (appearance_loss(rec_l, batch.left).mean()
                  + appearance_loss(rec_r, batch.right).mean())
            ds = smoothness_loss(s_l, batch.left) + smoothness_loss(s_r, batch.right)
            logits = self.discriminator(torch.cat([rec_l, rec_r]))
            gan = 2.0 * functional.binary_cross_entropy_with_logits(logits,
                                                                    torch.ones_like(logits))
            total = total + (c.alpha * (ap + c.alpha_ds * ds) + c.beta * gan) / len(scales)
            for key, v in (("appearance", ap), ("smoothness", ds), ("adversarial", gan)):
                parts[key] += float(v.detach()) / len(scales)
            if not recons:
                recons = [rec_l.detach(), rec_r.detach()]
        parts["total"] = float(total.detach())
        return LossTerms(total, parts, recons)

    @property
    def adversary(self) -> nn.Module:
        """The discriminator: the trainer updates it with an optimiser of its own."""
        return self.discriminator

    def adversary_loss(self, batch: StereoBatch, reconstructions: list[torch.Tensor]
                       ) -> torch.Tensor:
        """Cross-entropy of the discriminator: input views real, reconstructions fake."""
        real = self.discriminator(torch.cat([batch.left, batch.right]))
        fake = self.discriminator(torch.cat(reconstructions))
        return (functional.binary_cross_entropy_with_logits(real, torch.ones_like(real))
                + functional.binary_cross_entropy_with_logits(fake, torch.zeros_like(fake)))
