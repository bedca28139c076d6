import cv2
import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.surface import StereoConfig, StereoDepth, depth_accuracy
from tests.conftest import DATA


@pytest.mark.parametrize("wls, median_mm", [(True, 1.0), (False, 1.5)])
def test_stereo_depth_against_the_phantom(vga_scene, vga_frame, wls, median_mm):
    scene, _ = vga_scene
    _, frame = vga_frame
    surf = StereoDepth(scene.rig, StereoConfig(wls=wls)).compute(frame.left.rgb, frame.right.rgb)
    acc = depth_accuracy(surf, frame.left.depth, frame.left.part == 1)
    # ~100 mm away with a 5 mm baseline at 640 x 512: a tenth of a pixel is ~0.7 mm of depth
    assert acc.median_mm < median_mm and acc.coverage > 0.7
    assert acc.p90_mm < 5.0


@pytest.mark.parametrize("cross_check, p90_mm", [(True, 2.5), (False, 3.5)])
def test_a_narrowed_depth_search_keeps_the_tissue_and_drops_what_is_nearer(
        vga_scene, vga_frame, cross_check, p90_mm):
    """Searching only the tissue's depths (what the pipeline's updates do) gives its depth as
    well as the full search (p90 2.0 mm here), and what lies nearer than the range is left
    unknown."""
    scene, _ = vga_scene
    _, frame = vga_frame
    tissue = frame.left.part == 1
    z = frame.left.depth[tissue]
    near, far = float(z.min()) / 1.25, float(z.max()) * 1.25
    stereo = StereoDepth(scene.rig)
    lo, num = stereo._search_range((near, far))
    assert lo > 0 and lo + num < stereo._num_disp  # narrower at both ends
    full = depth_accuracy(stereo.compute(frame.left.rgb, frame.right.rgb), frame.left.depth,
                          tissue)
    narrow = depth_accuracy(stereo.compute(frame.left.rgb, frame.right.rgb, (near, far),
                                           cross_check), frame.left.depth, tissue)
    assert abs(narrow.median_mm - full.median_mm) < 0.1 and narrow.p90_mm < p90_mm
    assert narrow.coverage > 0.8
    # a range starting at the tissue's median depth: the nearer half is unknown
    half = stereo.compute(frame.left.rgb, frame.right.rgb, (float(np.median(z)), far),
                          cross_check).depth
    nearer = tissue & (frame.left.depth < 0.95 * np.median(z))
    farther = tissue & (frame.left.depth > 1.05 * np.median(z))
    assert nearer.sum() > 1000 and np.mean(half[nearer] > 0) < 0.02
    assert np.mean(half[farther] > 0) > 0.8


def test_a_band_of_rows_is_matched_alone_and_as_well(vga_scene, vga_frame):
    """Matching only some rows (a pipeline update where the probe senses) gives those rows'
    depth as well as the whole frame does and leaves every other row unknown."""
    scene, _ = vga_scene
    _, frame = vga_frame
    tissue = frame.left.part == 1
    stereo = StereoDepth(scene.rig)
    band = stereo.compute(frame.left.rgb, frame.right.rgb, rows=(200, 300)).depth
    full = stereo.compute(frame.left.rgb, frame.right.rgb).depth
    seen_rows = np.nonzero((band > 0).any(axis=1))[0]
    assert 200 <= seen_rows.min() <= 202 and 297 <= seen_rows.max() <= 299
    inside = np.zeros_like(tissue)
    inside[200:300] = True
    err_band = np.abs(band - frame.left.depth)[inside & tissue & (band > 0)]
    err_full = np.abs(full - frame.left.depth)[inside & tissue & (full > 0)]
    assert np.mean(band[inside & tissue] > 0) > 0.8
    assert np.median(err_band) < 1.0 and np.median(err_band) < 1.3 * np.median(err_full)
    with pytest.raises(DataError, match="empty"):
        stereo.compute(frame.left.rgb, frame.right.rgb, rows=(300, 300))


def test_left_depth_is_on_the_left_grid():
    """A plane's rectified disparity lifts to its true depth at every left pixel, for a real
    (rotated, distorted) laparoscope calibration."""
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.surface.stereo import RectifiedGrid

    rig = load_stereo_calibration(DATA / "scared_endoscope_calibration.yaml",
                                  image_size=(1280, 1024))
    grid = RectifiedGrid(rig)
    rect = grid.rect
    assert not np.allclose(rect.R1, np.eye(3), atol=1e-3)
    z = 80.0
    h, w = rig.left.height, rig.left.width
    # the plane z = 80 of the left frame, seen through the rectified left camera
    pts = rig.left.pixel_rays() * z
    p_rect = pts @ rect.R1.T
    x = p_rect[..., 0] / p_rect[..., 2] * rect.focal_px + rect.P1[0, 2]
    y = p_rect[..., 1] / p_rect[..., 2] * rect.P1[1, 1] + rect.P1[1, 2]
    disp = np.full((h, w), np.nan, np.float32)
    ok = (x >= 0) & (x < w - 0.5) & (y >= 0) & (y < h - 0.5)
    xi, yi = np.round(x[ok]).astype(int), np.round(y[ok]).astype(int)
    disp[yi, xi] = (rect.focal_px * rect.baseline_mm / p_rect[..., 2][ok]).astype(np.float32)
    depth = grid.left_depth(disp)
    known = depth > 0
    assert known.mean() > 0.5
    # the disparity is exact where written; nearest sampling picks a pixel of the same plane
    assert np.abs(depth[known] - z).max() < 1e-3


def test_size_mismatch_is_a_clear_error(vga_scene, vga_frame):
    scene, _ = vga_scene
    _, frame = vga_frame
    with pytest.raises(DataError, match="calibration is 640 x 512"):
        StereoDepth(scene.rig).compute(frame.left.rgb[:100], frame.right.rgb)


def test_matching_both_ways_up_removes_the_slant_bias():
    """Tissue seen at a slant (its depth grows up the image): SGBM's downward paths pull each
    disparity towards the rows above (too large: the depth short); matched upside down as
    well and averaged, the bias is gone (against the renderer's true disparity)."""
    from radioguide.phantom.two_sites import TwoSiteConfig, two_site_poses
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig

    cfg = TwoSiteConfig(width=480, height=384)
    scene = Scene(SceneConfig(seed=0, laparoscope=LaparoscopeConfig(width=480, height=384)))
    poses, _, _ = two_site_poses(scene, cfg)
    frame = Renderer(scene).render_frame(poses[150], seed=1)  # mid-pan: the probe out of view
    rig = scene.rig
    assert np.allclose(rig.R, np.eye(3)) and not np.any(rig.left.dist)  # rectified = raw grid
    fb = rig.left.K[0, 0] * abs(float(rig.T.ravel()[0]))
    z = frame.left.depth.astype(np.float64)
    tissue = (frame.left.part == 1) & (z > 0)
    true_disp = np.where(tissue, fb / np.maximum(z, 1e-6), np.nan)
    assert np.nanmedian(np.gradient(true_disp, axis=0)) < -0.01  # nearer down the image
    gray = [cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in (frame.left.rgb, frame.right.rgb)]
    bias = {}
    for symmetric in (False, True):
        disp = StereoDepth(rig, StereoConfig(symmetric=symmetric))._disparity(*gray)
        ok = np.isfinite(disp) & tissue
        assert ok.mean() > 0.6 * tissue.mean()
        bias[symmetric] = float(np.median(disp[ok] - true_disp[ok]))
    assert bias[False] > 0.1  # 0.16 px here: the depth ~1 % short at 110 mm
    assert abs(bias[True]) < 0.06  # 0.03 px
