import numpy as np
import pytest
import torch
from skimage.metrics import structural_similarity

from radioguide.errors import DataError
from radioguide.learn import (
    appearance_loss,
    depth_metrics,
    lr_consistency_loss,
    smoothness_loss,
    ssim,
    warp_horizontal,
)


def test_ssim_matches_scikit_image():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (40, 50))
    b = np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1)
    ours = ssim(torch.tensor(a)[None, None], torch.tensor(b)[None, None])[0, 0].numpy()
    _, ref = structural_similarity(a, b, win_size=3, data_range=1.0, full=True,
                                   use_sample_covariance=False, K1=0.01, K2=0.03)
    inner = (slice(1, -1), slice(1, -1))  # the borders differ only in padding
    assert np.allclose(ours[inner], ref[inner], atol=1e-6)


def test_warping_with_the_true_disparity_rebuilds_the_left_view(vga_scene, vga_frame):
    """Phantom: the right image sampled at x - d (true rectified disparity) is the left image."""
    import cv2

    scene, _ = vga_scene
    _, frame = vga_frame
    rect = scene.rig.rectify()
    left, right = rect.remap(frame.left.rgb, frame.right.rgb)
    depth_l = cv2.remap(frame.left.depth, *rect.map_left, cv2.INTER_NEAREST)
    disp = np.where(depth_l > 0, rect.focal_px * rect.baseline_mm / np.maximum(depth_l, 1e-6), 0)
    lt, rt = (torch.tensor(im, dtype=torch.float32).permute(2, 0, 1)[None] / 255.0
              for im in (left, right))
    d = torch.tensor(disp, dtype=torch.float32)[None, None]
    warped = warp_horizontal(rt, d)
    tissue = torch.tensor((depth_l > 0) & (cv2.remap(frame.left.part, *rect.map_left,
                                                      cv2.INTER_NEAREST) == 1))
    err_true = (warped - lt).abs().mean(1)[0][tissue].mean()
    err_zero = (warp_horizontal(rt, torch.zeros_like(d)) - lt).abs().mean(1)[0][tissue].mean()
    assert err_true < 0.03 and err_true < 0.5 * err_zero
    loss_true = appearance_loss(warped, lt)[0, 0][tissue].mean()
    loss_off = appearance_loss(warp_horizontal(rt, d + 2.0), lt)[0, 0][tissue].mean()
    assert loss_true < loss_off


def test_smoothness_and_consistency():
    img = torch.zeros(1, 3, 20, 30)
    flat = torch.full((1, 1, 20, 30), 5.0)
    ramp = flat + torch.linspace(0, 3, 30)[None, None, None]
    assert smoothness_loss(flat, img) == pytest.approx(0.0, abs=1e-7)
    assert smoothness_loss(ramp, img) > 0
    edge = img.clone()
    edge[..., 15:] = 1.0  # an image edge where the disparity jumps costs less
    step = flat.clone()
    step[..., 15:] = 8.0
    assert smoothness_loss(step, edge) < smoothness_loss(step, img)
    assert lr_consistency_loss(flat, flat) == pytest.approx(0.0, abs=1e-6)
    assert lr_consistency_loss(flat, flat + 1.0) == pytest.approx(1.0, abs=1e-5)


def test_gradients_reach_the_disparity():
    img_l, img_r = torch.rand(1, 3, 16, 24), torch.rand(1, 3, 16, 24)
    d = torch.full((1, 1, 16, 24), 2.0, requires_grad=True)
    loss = appearance_loss(warp_horizontal(img_r, d), img_l).mean() + smoothness_loss(d, img_l)
    loss.backward()
    assert d.grad is not None and torch.isfinite(d.grad).all() and d.grad.abs().sum() > 0


def test_metrics_against_hand_computed_values():
    truth = np.array([[10.0, 20.0], [40.0, 0.0]])  # one unknown pixel
    pred = np.array([[11.0, 18.0], [40.0, 5.0]])
    m = depth_metrics(pred, truth)
    assert m.n_pixels == 3
    assert m.abs_rel == pytest.approx((0.1 + 0.1 + 0.0) / 3)
    assert m.sq_rel == pytest.approx((1 / 10 + 4 / 20 + 0) / 3)
    assert m.rmse == pytest.approx(np.sqrt((1 + 4 + 0) / 3))
    assert m.rmse_log == pytest.approx(np.sqrt((np.log(1.1) ** 2 + np.log(0.9) ** 2) / 3))
    assert m.a1 == 1.0
    scaled = depth_metrics(pred * 3.0, truth, median_scaling=True)  # medians 54 -> 20
    assert scaled.scale == pytest.approx(20 / 54)
    assert scaled.abs_rel == pytest.approx(depth_metrics(pred * 20 / 18, truth).abs_rel)
    capped = depth_metrics(pred, truth, max_depth_mm=30.0)
    assert capped.n_pixels == 2
    with pytest.raises(DataError, match="no valid"):
        depth_metrics(pred, np.zeros_like(truth))
    with pytest.raises(DataError, match="no valid"):
        depth_metrics(pred, np.full_like(truth, np.nan))
    nan_truth = truth.copy()
    nan_truth[0, 0] = np.nan  # NaN means unknown, like 0
    assert depth_metrics(pred, nan_truth).n_pixels == 2
    with pytest.raises(DataError, match="shape"):
        depth_metrics(pred[:1], truth)


def test_disparity_depth_conversions():
    from radioguide.learn import depth_to_disparity, disparity_to_depth, sigmoid_to_depth

    s = torch.linspace(0, 1, 11)
    d = sigmoid_to_depth(s, 10.0, 300.0)
    assert d[0] == pytest.approx(300.0) and d[-1] == pytest.approx(10.0)
    assert torch.all(d[1:] < d[:-1])  # more disparity, nearer
    z = torch.tensor([50.0, 100.0, 150.0])
    disp = depth_to_disparity(z, 640.0, 5.0)
    assert torch.allclose(disp, torch.tensor([64.0, 32.0, 64.0 / 3]))
    assert torch.allclose(disparity_to_depth(disp, 640.0, 5.0), z)
