"""The map's grid helpers: the incrementally updated smoothing against smoothing from scratch,
and the sub-grid minimum against an analytic quadratic."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from radioguide.gamma.grid_ops import SmoothedGrid, quadratic_minimum, smoothed, smoothed_over


def _grid(rng: np.random.Generator, shape: tuple[int, int] = (90, 160)) -> np.ndarray:
    v = rng.gamma(2.0, 50.0, shape)
    v[rng.random(shape) < 0.3] = np.nan  # unread cells
    v[:, 120:] = np.nan  # a part of the view no reading reached yet
    return v


def _same_on_known(got: np.ndarray, v: np.ndarray, sigma: float) -> None:
    known = np.isfinite(v)
    np.testing.assert_allclose(got[known], smoothed(v, sigma)[known], rtol=1e-12, atol=1e-9)


def test_smoothed_ignores_unread_cells() -> None:
    """The smoothing of the known cells only: a constant map with holes stays constant."""
    v = np.full((40, 50), 7.0)
    v[10:20, 5:30] = np.nan
    np.testing.assert_allclose(smoothed(v, 3.0), 7.0, rtol=1e-12)


def test_smoothed_grid_updates_equal_a_smoothing_from_scratch() -> None:
    """Local changes (inside, at the edges and corners), cells read for the first time (also
    beyond the known cells' box), and a change of every cell: on the known cells, each call
    equals ``smoothed`` of the whole new grid."""
    rng = np.random.default_rng(3)
    for sigma in (1.0, 2.4, 5.0):
        grid = SmoothedGrid(sigma)
        v = _grid(rng)
        _same_on_known(grid(v), v, sigma)
        for r0, c0 in ((40, 70), (0, 0), (85, 110), (0, 114), (60, 0), (30, 125), (84, 151)):
            v = v.copy()
            patch = v[r0:r0 + 6, c0:c0 + 9]
            patch[...] = np.where(np.isnan(patch), rng.gamma(2.0, 50.0, patch.shape),
                                  patch * 1.5)
            _same_on_known(grid(v), v, sigma)
        v = v * 0.9  # the background moved: every cell changes
        _same_on_known(grid(v), v, sigma)
        _same_on_known(grid(v), v, sigma)


def test_smoothed_grid_of_values_in_parts_follows_their_scale_without_smoothing_again(
        monkeypatch) -> None:
    """Values given as base + scale * slope (a map shrunk towards a moving background): each
    call equals ``smoothed`` of the whole sum; a new scale alone smooths no cell again, and
    cells read for the first time redo the mask's smoothing."""
    rng = np.random.default_rng(5)
    sigma = 2.4
    grid = SmoothedGrid(sigma)
    base = _grid(rng)
    slope = np.where(np.isfinite(base), rng.random(base.shape), np.nan)
    calls = []
    real = ndimage.gaussian_filter
    monkeypatch.setattr(ndimage, "gaussian_filter",
                        lambda a, s, **kw: calls.append(a.shape) or real(a, s, **kw))

    def smoothings(scale: float) -> int:
        calls.clear()
        got = grid(base, slope, scale)
        n = len(calls)
        _same_on_known(got, base + scale * slope, sigma)
        return n

    assert smoothings(3.0) == 3  # the base's, the slope's and the mask's
    assert [smoothings(scale) for scale in (3.1, 0.0, 40.0)] == [0, 0, 0]
    base, slope = base.copy(), slope.copy()
    base[40:44, 70:75] *= 1.5  # cells read again: their values change
    assert smoothings(2.0) == 2
    base[10:13, 125:129] = 80.0  # cells read for the first time
    slope[10:13, 125:129] = 0.5
    assert smoothings(2.0) == 3


def test_smoothed_over_keeps_one_grid_per_sigma_and_masks_unlabelled_cells() -> None:
    rng = np.random.default_rng(4)
    v = _grid(rng)
    labels, _ = ndimage.label(np.nan_to_num(v) > 150.0)
    grids: dict[float, SmoothedGrid] = {}
    for sigma in (1.5, 3.0, 1.5):
        out = smoothed_over(v, sigma, labels.astype(np.int32), grids)
        inside = labels > 0
        np.testing.assert_allclose(out[inside], smoothed(v, sigma)[inside], rtol=1e-12)
        assert np.all(out[~inside] == -np.inf)
    assert sorted(grids) == [1.5, 3.0]


def _samples(spacing: tuple[float, float, float]) -> np.ndarray:
    """(27, 3) a 3 x 3 x 3 grid about the origin, a little sheared (a tilted surface's cells)."""
    g = np.stack(np.meshgrid(*[np.arange(-1.0, 2.0) * s for s in spacing], indexing="ij"),
                 -1).reshape(-1, 3)
    return g @ np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.05], [0.0, 0.0, 1.0]])


def test_quadratic_minimum_finds_a_bowls_minimum_between_the_samples() -> None:
    rng = np.random.default_rng(4)
    offsets = _samples((0.6, 0.6, 4.0))
    for _ in range(20):
        a = rng.normal(size=(3, 3))
        hessian = a @ a.T + np.diag([2.0, 2.0, 0.1])  # positive definite
        truth = rng.uniform(-1.0, 1.0, 3) * np.array([0.3, 0.3, 2.0])
        off = offsets - truth
        values = 7.0 + 0.5 * np.einsum("mi,ij,mj->m", off, hessian, off)
        found = quadratic_minimum(offsets, values, np.array([0.6, 0.6, 4.0]))
        assert found is not None
        np.testing.assert_allclose(found, truth, atol=1e-9)


def test_quadratic_minimum_refuses_a_saddle_and_a_minimum_out_of_reach() -> None:
    offsets = _samples((0.6, 0.6, 4.0))
    x, y, z = offsets.T
    assert quadratic_minimum(offsets, x * x - y * y + z * z, np.full(3, 5.0)) is None
    far = (x - 2.0) ** 2 + y * y + z * z  # a bowl whose minimum is 2 mm away
    assert quadratic_minimum(offsets, far, np.array([0.6, 0.6, 4.0])) is None
    np.testing.assert_allclose(quadratic_minimum(offsets, far, np.full(3, 3.0)),
                               [2.0, 0.0, 0.0], atol=1e-9)
    # too few samples to tell the cross terms: no fit
    assert quadratic_minimum(offsets[:6], far[:6], np.full(3, 3.0)) is None
