import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from radioguide.depth.geometric import backproject, blind_mask, icp_loss, rigid_fit
from radioguide.geometry.camera import PinholeCamera


def test_blind_mask_marks_pixels_seen_by_the_other_camera():
    d = torch.full((1, 1, 2, 10), 3.0)
    left = blind_mask(d, -1.0)[0, 0, 0]
    right = blind_mask(d, +1.0)[0, 0, 0]
    # left pixel x sees the right image at x - 3: inside for x >= 3
    assert left.tolist() == [0, 0, 0] + [1] * 7
    assert right.tolist() == [1] * 7 + [0, 0, 0]


def test_backproject_matches_the_camera_model():
    K = np.array([[80.0, 0, 30.5], [0, 82.0, 20.0], [0, 0, 1]])
    cam = PinholeCamera(K=K, width=64, height=48)
    depth = np.random.default_rng(0).uniform(50, 150, (48, 64))
    pts = backproject(torch.tensor(depth)[None, None], torch.tensor(K)[None])[0].numpy()
    v, u = np.mgrid[0:48, 0:64]
    ref = cam.backproject(np.column_stack([u.ravel(), v.ravel()]).astype(float), depth.ravel())
    assert np.allclose(pts, ref, atol=1e-9)


def test_rigid_fit_recovers_a_known_motion():
    rng = np.random.default_rng(1)
    src = rng.normal(0, 20, (200, 3))
    R = Rotation.from_rotvec([0.1, -0.2, 0.05]).as_matrix()
    t = np.array([3.0, -1.0, 2.0])
    dst = src @ R.T + t
    R_est, t_est = rigid_fit(torch.tensor(src)[None], torch.tensor(dst)[None])
    assert np.allclose(R_est[0].numpy(), R, atol=1e-9) and np.allclose(t_est[0].numpy(), t)


def _surface(n=40, seed=0):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(-20, 20, n), np.linspace(-15, 15, n))
    z = 100 + 5 * np.sin(x / 6) * np.cos(y / 5) + rng.normal(0, 0.01, x.shape)
    return torch.tensor(np.stack([x, y, z], -1).reshape(1, -1, 3))


def test_icp_loss_is_zero_for_identical_clouds_and_grows_with_misalignment():
    pts = _surface()
    ok = torch.ones(1, pts.shape[1], dtype=torch.bool)
    g = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    assert icp_loss(pts, pts, ok, ok, generator=g()) < 1e-6
    losses = []
    for bump in (0.0, 1.0, 3.0, 6.0):
        other = pts.clone()
        other[..., 2] += bump * torch.exp(-(other[..., 0] ** 2 + other[..., 1] ** 2) / 50)
        losses.append(float(icp_loss(pts, other, ok, ok, generator=g())))
    assert losses == sorted(losses) and losses[-1] > 10 * max(losses[0], 1e-3)


def test_icp_loss_uses_the_rig_as_initial_alignment():
    pts = _surface()
    ok = torch.ones(1, pts.shape[1], dtype=torch.bool)
    right = pts - torch.tensor([5.0, 0, 0])  # the same surface seen from a camera at +5 mm
    T = torch.eye(4, dtype=pts.dtype)[None].clone()
    T[0, 0, 3] = 5.0
    aligned = icp_loss(pts, right, ok, ok, T, generator=torch.Generator().manual_seed(0))
    assert aligned < 0.05


def test_icp_gradient_is_finite():
    pts = _surface().requires_grad_(True)
    other = (_surface(seed=1) + torch.tensor([0.0, 0.0, 1.0])).requires_grad_(True)
    ok = torch.ones(1, pts.shape[1], dtype=torch.bool)
    icp_loss(pts, other, ok, ok, generator=torch.Generator().manual_seed(0)).backward()
    assert torch.isfinite(pts.grad).all() and pts.grad.abs().sum() > 0
    assert torch.isfinite(other.grad).all()


@pytest.mark.parametrize("n", [10, 1000])
def test_icp_loss_draws_the_requested_points(n):
    pts = _surface()
    ok = torch.ones(1, pts.shape[1], dtype=torch.bool)
    assert torch.isfinite(icp_loss(pts, pts, ok, ok, n_points=n))
