"""Self-supervised depth losses: stereo warping, SSIM, appearance, smoothness, consistency.

The building blocks shared by SADepth (thesis ch. 4) and M3Depth (thesis ch. 5), after
C. Godard, O. Mac Aodha and G. Brostow, "Unsupervised monocular depth estimation with
left-right consistency", CVPR 2017:

- horizontal warping of a rectified image by a disparity map with ``grid_sample`` (the left
  view is rebuilt from the right one sampled at ``x - d``);
- SSIM on 3 x 3 blocks (mean filters, reflection padding; Z. Wang et al., TIP 2004);
- the appearance loss ``0.85 (1 - SSIM) / 2 + 0.15 |I - I'|``;
- the edge-aware disparity smoothness ``|dx d*| e^-|dx I| + |dy d*| e^-|dy I|`` on the
  mean-normalised disparity;
- the left-right disparity consistency ``|d_l - warp(d_r, d_l)|``.

Tensors are ``(B, C, H, W)`` float; disparities are in pixels of the tensor's width.
"""

from __future__ import annotations

import torch
from torch.nn import functional

__all__ = [
    "appearance_loss",
    "lr_consistency_loss",
    "smoothness_loss",
    "ssim",
    "warp_horizontal",
]


def warp_horizontal(image: torch.Tensor, disparity: torch.Tensor, sign: float = -1.0
                    ) -> torch.Tensor:
    """Sample ``image`` at ``x + sign * disparity`` along each row (bilinear, border padding).

    Args:
        image: (B, C, H, W) source image (e.g. the right view).
        disparity: (B, 1, H, W) disparity in pixels on the target grid (e.g. the left one).
        sign: -1 rebuilds the left view from the right one, +1 the right from the left.

    Returns:
        (B, C, H, W) the warped image.
    """
    b, _, h, w = image.shape
    xs = torch.linspace(-1.0, 1.0, w, device=image.device, dtype=image.dtype)
    ys = torch.linspace(-1.0, 1.0, h, device=image.device, dtype=image.dtype)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    shift = sign * disparity[:, 0] * (2.0 / max(w - 1, 1))
    grid = torch.stack([gx.expand(b, h, w) + shift, gy.expand(b, h, w)], dim=-1)
    return functional.grid_sample(image, grid, mode="bilinear", padding_mode="border",
                                  align_corners=True)


def ssim(x: torch.Tensor, y: torch.Tensor, c1: float = 0.01 ** 2, c2: float = 0.03 ** 2
         ) -> torch.Tensor:
    """Per-pixel SSIM on 3 x 3 blocks (images in [0, 1]).

    Returns:
        (B, C, H, W) SSIM in [-1, 1].
    """
    pad = (1, 1, 1, 1)
    x, y = functional.pad(x, pad, mode="reflect"), functional.pad(y, pad, mode="reflect")
    mu_x, mu_y = functional.avg_pool2d(x, 3, 1), functional.avg_pool2d(y, 3, 1)
    var_x = functional.avg_pool2d(x * x, 3, 1) - mu_x ** 2
    var_y = functional.avg_pool2d(y * y, 3, 1) - mu_y ** 2
    cov = functional.avg_pool2d(x * y, 3, 1) - mu_x * mu_y
    num = (2 * mu_x * mu_y + c1) * (2 * cov + c2)
    den = (mu_x ** 2 + mu_y ** 2 + c1) * (var_x + var_y + c2)
    return num / den


def appearance_loss(pred: torch.Tensor, target: torch.Tensor, alpha: float = 0.85
                    ) -> torch.Tensor:
    """``alpha (1 - SSIM) / 2 + (1 - alpha) L1``, per pixel, averaged over channels.

    Returns:
        (B, 1, H, W) the loss map.
    """
    s = torch.clamp((1.0 - ssim(pred, target)) / 2.0, 0.0, 1.0)
    l1 = (pred - target).abs()
    return (alpha * s + (1.0 - alpha) * l1).mean(dim=1, keepdim=True)


def smoothness_loss(disparity: torch.Tensor, image: torch.Tensor, mean_normalise: bool = True
                    ) -> torch.Tensor:
    """Edge-aware disparity smoothness (a scalar).

    Args:
        disparity: (B, 1, H, W) disparity.
        image: (B, C, H, W) the image whose edges allow disparity edges.
        mean_normalise: Divide the disparity by its mean first (Monodepth2); off, the loss is
            on the disparity as given (Monodepth1, disparity as a fraction of the width).
    """
    d = disparity / (disparity.mean(dim=(2, 3), keepdim=True) + 1e-7) if mean_normalise \
        else disparity
    dx = (d[..., :, 1:] - d[..., :, :-1]).abs()
    dy = (d[..., 1:, :] - d[..., :-1, :]).abs()
    ix = (image[..., :, 1:] - image[..., :, :-1]).abs().mean(1, keepdim=True)
    iy = (image[..., 1:, :] - image[..., :-1, :]).abs().mean(1, keepdim=True)
    return (dx * torch.exp(-ix)).mean() + (dy * torch.exp(-iy)).mean()


def lr_consistency_loss(disp_left: torch.Tensor, disp_right: torch.Tensor) -> torch.Tensor:
    """Mean ``|d_l - d_r(x - d_l)|``: the right disparity seen from the left must agree."""
    return (disp_left - warp_horizontal(disp_right, disp_left, -1.0)).abs().mean()
