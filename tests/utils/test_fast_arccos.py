"""The in-place arc cosine, numpy's and the polynomial, against numpy's in float64."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radioguide.utils import fast_arccos
from radioguide.utils.fast_arccos import arccos_inplace


@pytest.fixture(params=[False, True], ids=["polynomial", "numpy"], autouse=True)
def _either_way(request, monkeypatch):
    """Each test with the polynomial and with numpy's arccos (whichever this CPU would use)."""
    monkeypatch.setattr(fast_arccos, "_NUMPY_VECTORISED", request.param)


def test_the_arc_cosine_is_float64s_to_float32s_precision() -> None:
    x = np.concatenate([np.linspace(-1.0, 1.0, 40_001), [-1.0, 1.0, 0.0, -0.0]])
    x32 = x.astype(np.float32)
    reference = np.arccos(x32.astype(np.float64))
    out = arccos_inplace(x32)
    assert out is x32  # in place
    # A&S 4.4.46's 2e-8 rad, and float32's rounding of angles up to pi (ulp 2.4e-7)
    assert float(np.abs(out - reference).max()) < 1e-6
    assert out[-4] == np.float32(math.pi) or abs(float(out[-4]) - math.pi) < 3e-7
    assert abs(float(out[-3])) < 1e-6


def test_values_beyond_one_are_clipped_and_the_shape_kept() -> None:
    x = np.array([[1.5, -1.5], [0.5, -0.5]], np.float32)
    out = arccos_inplace(x.copy())
    assert out.shape == (2, 2) and out.dtype == np.float32
    np.testing.assert_allclose(out, np.arccos(np.clip(x.astype(np.float64), -1.0, 1.0)),
                               atol=1e-6)
