import numpy as np
from scipy.interpolate import NdBSpline
from scipy.optimize import brentq

from radioguide.sim.surface import make_phantom_surface


def _reference(surface):
    tx, ty = surface.knots()
    spline = NdBSpline((tx, ty), surface.coefficients.T, 3)
    x_min, x_max, y_min, y_max = surface.extent_mm

    def h(x, y):
        if not (x_min <= x < x_max and y_min <= y < y_max):
            return 0.0
        return float(spline([[x, y]])[0])

    return spline, h


def first_root(h, o, d, t_max, step=0.05):
    """First crossing of the ray o + t d with z = h(x, y), by a fine scan and Brent's method."""
    f = lambda t: o[2] + t * d[2] - h(o[0] + t * d[0], o[1] + t * d[1])  # noqa: E731
    ts = np.arange(0.0, t_max, step / np.linalg.norm(d))
    prev = f(ts[0])
    for a, b in zip(ts[:-1], ts[1:], strict=True):
        fb = f(b)
        if prev > 0 >= fb:
            return brentq(f, a, b, xtol=1e-12)
        prev = fb
    return np.nan


def test_height_matches_scipy_bspline():
    s = make_phantom_surface(seed=3)
    spline, _ = _reference(s)
    rng = np.random.default_rng(0)
    x0, x1, y0, y1 = s.extent_mm
    pts = np.column_stack([rng.uniform(x0, x1, 2000), rng.uniform(y0, y1, 2000)])
    h, hx, hy = s.height_and_gradient(pts[:, 0], pts[:, 1])
    np.testing.assert_allclose(h, spline(pts), atol=1e-10)
    np.testing.assert_allclose(hx, spline(pts, nu=(1, 0)), atol=1e-10)
    np.testing.assert_allclose(hy, spline(pts, nu=(0, 1)), atol=1e-10)
    assert s.height(x1 + 10, 50.0) == 0.0  # the table around the phantom


def test_phantom_shape_is_like_the_thesis_phantom():
    s = make_phantom_surface(size_mm=(300.0, 210.0), relief_mm=30.0, seed=5)
    x0, x1, y0, y1 = s.extent_mm
    assert x1 - x0 >= 300 and y1 - y0 >= 210
    X, Y = np.meshgrid(np.linspace(0, 300, 200), np.linspace(0, 210, 150))
    h = s.height(X, Y)
    assert 20.0 < h.max() <= 31.0 and h.min() >= 0.0
    assert h[0].max() < 0.5  # tapers to the edge
    assert np.all(s.height(np.linspace(-20, 320, 50), -3.0) == 0.0)  # the table beyond


def test_ray_intersection_matches_independent_root_finding():
    s = make_phantom_surface(seed=4)
    _, h = _reference(s)
    rng = np.random.default_rng(2)
    for _ in range(25):
        o = np.array([rng.uniform(60, 240), rng.uniform(50, 160), rng.uniform(60, 200)])
        d = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), -1.0])
        t = s.intersect_ray(o, d)
        ref = first_root(h, o, d, t_max=o[2] / -d[2] + 1)
        assert abs(t - ref) < 1e-7


def test_ray_pointing_up_misses():
    s = make_phantom_surface(seed=4)
    assert np.isnan(s.intersect_ray([150, 100, 80], [0.1, 0.0, 1.0]))
