import numpy as np

from radioguide.geometry.camera import PinholeCamera
from radioguide.surface import SurfaceEstimate
from radioguide.surface.fusion import DepthFusion


def _camera() -> PinholeCamera:
    return PinholeCamera(np.array([[100.0, 0, 16], [0, 100.0, 12], [0, 0, 1]]), 32, 24)


def test_fusion_averages_the_tissue_ignores_a_tool_and_takes_uncovered_tissue():
    cam = _camera()
    rng = np.random.default_rng(0)
    tissue = np.full((24, 32), 100.0)
    fusion = DepthFusion(tol_mm=3.0)
    frames = []
    for k in range(8):
        d = tissue + rng.normal(0, 0.5, tissue.shape)
        if k == 0:
            d[5:10, 5:10] = 60.0  # a tool in front in the first frame only
        if k >= 4:
            d[15:20, 20:25] = 70.0  # a tool arriving later
        frames.append(d)
        fused = fusion.add(SurfaceEstimate(d.astype(np.float32), cam, "stereo")).depth
    # noise falls with the frames; tissue the first frame's tool hid replaced its depth
    assert np.std(fused[:5] - 100.0) < 0.5 / np.sqrt(8) * 1.5
    assert np.all(np.abs(fused[5:10, 5:10] - 100.0) < 1.5)
    # the later tool is nearer than the fused tissue: ignored
    assert np.all(np.abs(fused[15:20, 20:25] - 100.0) < 1.5)
    np.testing.assert_allclose(fused[20:], np.mean(frames, axis=0)[20:], atol=1e-4)


def test_a_band_update_leaves_the_other_rows_as_they_were():
    cam = _camera()
    fusion = DepthFusion()
    first = np.full((24, 32), 100.0, np.float32)
    first[:, :4] = 0.0  # a hole
    before = fusion.add(SurfaceEstimate(first, cam, "stereo")).depth
    band = np.zeros((24, 32), np.float32)
    band[10:14] = 102.0
    after = fusion.add(SurfaceEstimate(band, cam, "stereo")).depth
    np.testing.assert_array_equal(after[:10], before[:10])
    np.testing.assert_array_equal(after[14:], before[14:])
    np.testing.assert_allclose(after[10:14, 4:], 101.0)
    np.testing.assert_allclose(after[10:14, :4], 102.0)  # the hole filled
    assert fusion.frames == 2
