"""The source fit's kernel against the count model, and its least squares against numpy's."""

from __future__ import annotations

import numpy as np

from radioguide.gamma.counts import CountModel, SourceInCamera
from radioguide.gamma.reading_log import ReadingLog
from radioguide.gamma.source_kernel import SourceKernel


class _Readings(SourceKernel):
    """The kernel's mixin over a log of readings alone."""

    def __init__(self, tips: np.ndarray, axes: np.ndarray) -> None:
        self.model = CountModel()
        self._readings = ReadingLog()
        for tip, axis in zip(tips, axes, strict=True):
            self._readings.append(1.0, 0.1, tip, axis, tip + 25.0 * axis, 25.0)


def _poses(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    tips = rng.uniform(-20, 20, (n, 3)) * [1, 1, 0.2] + [0, 0, 95.0]
    axes = rng.normal(0, 0.4, (n, 3)) + [0, 0, 1.0]
    return tips, axes / np.linalg.norm(axes, axis=1, keepdims=True)


def test_the_kernel_is_the_count_models_rate_of_a_unit_source_per_sensitivity():
    """Sources 0-12 mm below a tilted surface, probes leaning up to ~50 degrees: the float32
    kernel with attenuation is the count model's rate (no background) over S0 A."""
    rng = np.random.default_rng(0)
    tips, axes = _poses(rng, 300)
    fit = _Readings(tips, axes)
    normal = np.array([0.2, -0.1, -1.0])
    normal /= np.linalg.norm(normal)
    tops = rng.uniform(-15, 15, (6, 3)) * [1, 1, 0] + [0, 0, 120.0]
    depths = np.array([0.0, 2.0, 4.0, 6.0, 9.0, 12.0])
    sources = tops - depths[:, None] * normal
    got = fit._kernel(sources, fit._rows(np.arange(len(tips))), tops)
    model = fit.model
    want = np.array([[model.rate(t, a, [SourceInCamera(s, z, 1.0, normal)], background=False)
                      for t, a in zip(tips, axes, strict=True)]
                     for s, z in zip(sources, depths, strict=True)])
    want /= model.sensitivity_cps_per_mbq
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-9 * want.max())


def test_the_least_squares_of_background_and_amplitude_are_numpys():
    rng = np.random.default_rng(1)
    truth = rng.random(200)
    k = truth + 0.3 * rng.random((5, 200))  # candidates near the true kernel
    t = rng.uniform(0.05, 0.2, 200)
    c = rng.poisson(t * (20.0 + 300.0 * truth)).astype(float)
    sse, amp = SourceKernel._least_squares(k, c, t)
    for i in range(len(k)):
        design = np.stack([t, t * k[i]], axis=1)
        coef, res, _, _ = np.linalg.lstsq(design, c, rcond=None)
        assert coef[1] > 0  # the constraint amp >= 0 is not active
        np.testing.assert_allclose(amp[i], coef[1], rtol=1e-9)
        np.testing.assert_allclose(sse[i], res[0], rtol=1e-7)


def test_the_least_squares_beside_other_sources_are_numpys_over_the_whole_design():
    """Two other sources at fixed places, each with a free amplitude: the candidates' SSE and
    amplitude are those of the full design's least squares; a candidate that the others and
    the background explain better than any positive share gets amplitude 0 and their SSE."""
    rng = np.random.default_rng(2)
    truth, near, far = rng.random(200), rng.random(200), rng.random(200) ** 3
    k = truth + 0.3 * rng.random((5, 200))
    t = rng.uniform(0.05, 0.2, 200)
    c = rng.poisson(t * (20.0 + 300.0 * truth + 80.0 * near + 40.0 * far)).astype(float)
    fixed = np.stack([near, far], axis=1)
    sse, amp = SourceKernel._least_squares(k, c, t, SourceKernel.fixed_basis(t, fixed))
    for i in range(len(k)):
        design = np.column_stack([t, t * k[i], t[:, None] * fixed])
        coef, res, _, _ = np.linalg.lstsq(design, c, rcond=None)
        assert coef[1] > 0
        np.testing.assert_allclose(amp[i], coef[1], rtol=1e-8)
        np.testing.assert_allclose(sse[i], res[0], rtol=1e-7)
    # a candidate anti-correlated with the counts: amp 0, the others' fit alone
    sse0, amp0 = SourceKernel._least_squares(1.0 - truth[None], c, t,
                                             SourceKernel.fixed_basis(t, fixed))
    coef, res, _, _ = np.linalg.lstsq(np.column_stack([t, t[:, None] * fixed]), c, rcond=None)
    assert amp0[0] == 0.0
    np.testing.assert_allclose(sse0[0], res[0], rtol=1e-7)
