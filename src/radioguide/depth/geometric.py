"""M3Depth's 3D geometric consistency and blind masking (thesis ch. 5).

- :func:`blind_mask`: the mask ``M^{l,r}`` of pixels whose disparity-shifted position still
  falls inside the other image; pixels the other camera cannot see give no learning signal.
- :func:`backproject`: depth maps to camera-frame point clouds with the intrinsics ``K``.
- :func:`rigid_fit`: the closed-form least-squares rotation and translation between matched
  points (K. S. Arun, T. S. Huang and S. D. Blostein, TPAMI 1987; SVD), differentiable.
- :func:`icp_loss`: the ICP residual between the left and right clouds on a random subset of
  points (1000 in the thesis), after R. Mahjourian, M. Wicke and A. Angelova, "Unsupervised
  learning of depth and ego-motion from monocular video using 3D geometric constraints",
  CVPR 2018: closest-point correspondences (S. Rusinkiewicz and M. Levoy, 3DIM 2001) are found
  without gradients, the rigid fit and the residual carry the gradients to both depth maps.

Lengths in the units of the depth maps (mm in radioguide).
"""

from __future__ import annotations

import torch

__all__ = ["backproject", "blind_mask", "icp_loss", "rigid_fit"]


def blind_mask(disparity: torch.Tensor, sign: float) -> torch.Tensor:
    """Pixels whose match in the other view lies inside the image.

    Args:
        disparity: (B, 1, H, W) disparity in pixels.
        sign: -1 for the left view (its match is at ``x - d``), +1 for the right one.

    Returns:
        (B, 1, H, W) float mask, 1 where the match is inside ``[0, W - 1]``.
    """
    w = disparity.shape[-1]
    xs = torch.arange(w, device=disparity.device, dtype=disparity.dtype).view(1, 1, 1, w)
    shifted = xs + sign * disparity
    return ((shifted >= 0) & (shifted <= w - 1)).to(disparity.dtype)


def backproject(depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Camera-frame points of every pixel.

    Args:
        depth: (B, 1, H, W) z.
        K: (B, 3, 3) intrinsics of the depth map's grid.

    Returns:
        (B, H * W, 3) points.
    """
    b, _, h, w = depth.shape
    ys, xs = torch.meshgrid(torch.arange(h, device=depth.device, dtype=depth.dtype),
                            torch.arange(w, device=depth.device, dtype=depth.dtype),
                            indexing="ij")
    fx, fy = K[:, 0, 0].view(b, 1), K[:, 1, 1].view(b, 1)
    cx, cy = K[:, 0, 2].view(b, 1), K[:, 1, 2].view(b, 1)
    z = depth.reshape(b, -1)
    x = (xs.reshape(1, -1) - cx) / fx * z
    y = (ys.reshape(1, -1) - cy) / fy * z
    return torch.stack([x, y, z], dim=-1)


def rigid_fit(source: torch.Tensor, target: torch.Tensor
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """Least-squares ``R, t`` with ``target ~ R source + t`` (Arun et al. 1987).

    Args:
        source: (B, N, 3) points.
        target: (B, N, 3) matched points.

    Returns:
        (B, 3, 3) rotations (det +1) and (B, 3) translations.
    """
    mu_s, mu_t = source.mean(dim=1, keepdim=True), target.mean(dim=1, keepdim=True)
    H = (source - mu_s).transpose(1, 2) @ (target - mu_t)
    U, _, Vt = torch.linalg.svd(H)
    d = torch.sign(torch.linalg.det(Vt.transpose(1, 2) @ U.transpose(1, 2)))
    D = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], dim=-1))
    R = Vt.transpose(1, 2) @ D @ U.transpose(1, 2)
    t = mu_t[:, 0] - (R @ mu_s.transpose(1, 2))[..., 0]
    return R, t


def _closest(source: torch.Tensor, target: torch.Tensor, target_valid: torch.Tensor
             ) -> torch.Tensor:
    dist = torch.cdist(source, target)
    dist = dist.masked_fill(~target_valid[:, None, :], float("inf"))
    return dist.argmin(dim=-1)


def icp_loss(points_left: torch.Tensor, points_right: torch.Tensor,
             valid_left: torch.Tensor, valid_right: torch.Tensor,
             T_left_right: torch.Tensor | None = None, n_points: int = 1000,
             iterations: int = 3, generator: torch.Generator | None = None) -> torch.Tensor:
    """ICP residual between the left and right clouds (a scalar; 0 for identical clouds).

    Args:
        points_left: (B, N, 3) left-camera points.
        points_right: (B, N, 3) right-camera points (the right map's pixels, same grid).
        valid_left: (B, N) bool, points to use (blind mask and valid depth).
        valid_right: (B, N) bool.
        T_left_right: Optional (B, 4, 4) right-to-left camera transform (the rig's
            extrinsics, the initial alignment); identity if None.
        n_points: Random pixels drawn (the same pixels from both maps).
        iterations: Correspondence / fit rounds.
        generator: Random generator for the draw (seeded runs).

    Returns:
        Mean distance between matched points after the final rigid fit.
    """
    b = points_left.shape[0]
    if T_left_right is not None:
        R0, t0 = T_left_right[:, :3, :3], T_left_right[:, :3, 3]
        points_right = points_right @ R0.transpose(1, 2) + t0[:, None, :]

    def draw(valid: torch.Tensor) -> torch.Tensor:
        weights = valid.to(torch.float32) + 1e-6
        return torch.multinomial(weights, n_points, replacement=True, generator=generator)

    # the same pixels of both maps: identical clouds give exactly zero
    idx = draw(valid_left & valid_right)
    src = torch.gather(points_left, 1, idx[..., None].expand(-1, -1, 3))
    dst = torch.gather(points_right, 1, idx[..., None].expand(-1, -1, 3))
    ok_src = torch.gather(valid_left, 1, idx)
    ok_dst = torch.gather(valid_right, 1, idx)
    R = torch.eye(3, dtype=src.dtype, device=src.device).expand(b, 3, 3)
    t = torch.zeros(b, 3, dtype=src.dtype, device=src.device)
    with torch.no_grad():
        for _ in range(iterations):
            moved = src @ R.transpose(1, 2) + t[:, None, :]
            match = _closest(moved, dst, ok_dst)
            R, t = rigid_fit(src, torch.gather(dst, 1, match[..., None].expand(-1, -1, 3)))
        match = _closest(src @ R.transpose(1, 2) + t[:, None, :], dst, ok_dst)
    matched = torch.gather(dst, 1, match[..., None].expand(-1, -1, 3))
    R, t = rigid_fit(src, matched)
    residual = (src @ R.transpose(1, 2) + t[:, None, :] - matched).norm(dim=-1)
    weight = ok_src.to(residual.dtype)
    return (residual * weight).sum() / weight.sum().clamp_min(1.0)
