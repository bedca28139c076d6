"""Disparity and depth: the network's sigmoid output to depth, and stereo disparity to depth.

- A sigmoid output ``s`` in [0, 1] is mapped to depth ``1 / (a s + b)`` with ``b = 1/max``
  and ``a = 1/min - 1/max``, so the depth stays in ``[min, max]`` (Godard et al., ICCV 2019).
- A rectified disparity ``d`` (px) is depth ``f b / d`` with the rig's focal length ``f`` (px)
  and baseline ``b`` (mm).
"""

from __future__ import annotations

import torch

__all__ = ["depth_to_disparity", "disparity_to_depth", "sigmoid_to_depth"]


def sigmoid_to_depth(s: torch.Tensor, min_depth_mm: float = 10.0, max_depth_mm: float = 300.0
                     ) -> torch.Tensor:
    """Bounded depth from a sigmoid disparity in [0, 1]."""
    a = 1.0 / min_depth_mm - 1.0 / max_depth_mm
    return 1.0 / (a * s + 1.0 / max_depth_mm)


def disparity_to_depth(disparity_px: torch.Tensor, focal_px: float, baseline_mm: float,
                       eps: float = 1e-6) -> torch.Tensor:
    """Metric depth (mm) of a rectified disparity (px)."""
    return focal_px * baseline_mm / disparity_px.clamp_min(eps)


def depth_to_disparity(depth_mm: torch.Tensor, focal_px: float, baseline_mm: float,
                       eps: float = 1e-6) -> torch.Tensor:
    """Rectified disparity (px) of a metric depth (mm)."""
    return focal_px * baseline_mm / depth_mm.clamp_min(eps)
