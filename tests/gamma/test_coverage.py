"""The coverage layer: what a source below each cell would have given the readings."""

import numpy as np

from radioguide.gamma import CountModel, GammaMap, SourceInCamera
from radioguide.geometry.camera import PinholeCamera
from radioguide.surface import SurfaceEstimate

CAM = PinholeCamera.from_fov(320, 256, 70.0)


def _readings(rng, n):
    """Probe poses 25 mm over a flat tissue 120 mm away (tip, unit axis)."""
    out = []
    for _ in range(n):
        hit = np.array([rng.uniform(-15, 15), rng.uniform(-10, 10), 120.0])
        axis = np.array([rng.normal(0, 0.15), rng.normal(0, 0.15), 1.0])
        axis /= np.linalg.norm(axis)
        out.append((hit - 25.0 * axis, axis))
    return out


def test_coverage_is_the_count_models_expectation_of_a_source_below_each_cell():
    """Against the count model itself (no attenuation, where the model's oblique path and the
    layer's vertical one agree): on cells inside a reading's footprint every reading's
    expected counts of a source 6 mm below the cell are summed; cells no footprint reached
    are 0."""
    model = CountModel(mu_per_mm=0.0)
    surf = SurfaceEstimate(np.full((256, 320), 120.0, np.float32), CAM, "plane")
    gm = GammaMap(surf, model, step=4, coverage_depth_mm=6.0)
    poses = _readings(np.random.default_rng(4), 12)
    for tip, axis in poses:
        assert gm.add_reading(3, 0.04, tip, axis, float(120.0 - tip[2]) / axis[2])
    cov = gm.coverage(activity_mbq=1.5)
    rng = np.random.default_rng(5)
    reached = np.argwhere(gm.weight > 0)
    for i, j in reached[rng.choice(len(reached), 40, replace=False)]:
        cell = gm.points[i, j]
        src = SourceInCamera(cell + np.array([0, 0, 6.0]), 6.0, 1.5, np.array([0, 0, -1.0]))
        expected = 0.0
        for tip, axis in poses:
            v = cell - tip
            inside = v @ axis / np.linalg.norm(v) >= np.cos(np.radians(model.fwhm_deg / 2))
            if inside:
                expected += 0.04 * model.rate(tip, axis, [src], background=False)
        np.testing.assert_allclose(cov[i, j], expected, rtol=1e-6)
    assert np.all(cov[gm.weight == 0] == 0)
    assert cov[gm.weight > 0].min() > 0


def test_coverage_grows_with_the_scan_and_with_activity_and_falls_with_depth():
    surf = SurfaceEstimate(np.full((256, 320), 120.0, np.float32), CAM, "plane")
    shallow = GammaMap(surf, CountModel(), step=4, coverage_depth_mm=2.0)
    deep = GammaMap(surf, CountModel(), step=4, coverage_depth_mm=12.0)
    poses = _readings(np.random.default_rng(1), 30)
    for k, (tip, axis) in enumerate(poses):
        for gm in (shallow, deep):
            gm.add_reading(2, 0.04, tip, axis, float(120.0 - tip[2]) / axis[2])
        if k == 9:
            early = shallow.coverage().copy()
    late = shallow.coverage()
    read = shallow.weight > 0
    assert np.all(late[read] >= early[read]) and late.sum() > early.sum()
    np.testing.assert_allclose(shallow.coverage(2.0), 2.0 * late)
    assert np.all(deep.coverage()[read] < late[read])
