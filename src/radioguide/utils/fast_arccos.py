"""The arc cosine of float32 arrays in place: numpy's where it is vectorised, else a polynomial.

numpy's float32 ``arccos`` runs a SIMD kernel only on CPUs with AVX-512 (``X86_V4``: 0.37 ns
an element on this project's 2-core AMD EPYC machine). Elsewhere it is libm's scalar one,
which a previous machine timed at 16 ns an element, most of the cost of a gamma map's
source-fit kernel (:mod:`radioguide.gamma.source_kernel`). There the polynomial is used:
Hastings' approximation, as given by M. Abramowitz and I. A. Stegun, *Handbook of
Mathematical Functions* (1964), eq. 4.4.46: ``arccos x = sqrt(1 - x) (a0 + a1 x + ... +
a7 x^7)`` for ``0 <= x <= 1`` with an error of at most 2e-8 rad, and
``arccos(-x) = pi - arccos x``: a square root and a Horner scheme, each a vectorised pass (in
float32: at most 4.2e-7 rad off over [-1, 1]; 10.6 ns an element on the AVX-512 machine, so
not used there). Which one numpy dispatches to is asked of
``numpy.lib.introspect.opt_func_info`` (numpy 2); without it, the polynomial.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["arccos_inplace"]

# A&S 4.4.46, a7 first (for Horner's scheme)
_COEFFICIENTS = (-0.0012624911, 0.0066700901, -0.0170881256, 0.0308918810, -0.0501743046,
                 0.0889789874, -0.2145988016, 1.5707963050)


def _numpy_is_vectorised() -> bool:
    """Whether numpy's float32 ``arccos`` runs a SIMD kernel on this CPU."""
    try:
        from numpy.lib.introspect import opt_func_info
        current = opt_func_info(func_name="^arccos$", signature="float32")["arccos"]["ff"]
    except (ImportError, KeyError, TypeError):
        return False
    return not str(current.get("current", "baseline")).startswith("baseline")


_NUMPY_VECTORISED = _numpy_is_vectorised()


def arccos_inplace(x: NDArray[np.float32]) -> NDArray[np.float32]:
    """``arccos(clip(x, -1, 1))`` in radians, written over ``x`` (float32, any shape).

    Returns:
        ``x``, now holding the angles in [0, pi].
    """
    if _NUMPY_VECTORISED:
        np.clip(x, np.float32(-1.0), np.float32(1.0), out=x)
        return np.arccos(x, out=x)
    return _polynomial_arccos(x)


def _polynomial_arccos(x: NDArray[np.float32]) -> NDArray[np.float32]:
    """:func:`arccos_inplace` by A&S 4.4.46 (the module's docstring)."""
    f4 = np.float32
    sign = np.copysign(f4(1.0), x)  # arccos(-a) = pi/2 - (arccos(a) - pi/2)
    a = np.minimum(np.abs(x), f4(1.0))
    poly = np.full_like(a, _COEFFICIENTS[0])
    for coefficient in _COEFFICIENTS[1:]:
        poly *= a
        poly += f4(coefficient)
    np.subtract(f4(1.0), a, out=a)
    np.sqrt(a, out=a)
    a *= poly
    a -= f4(0.5 * math.pi)
    a *= sign
    np.add(a, f4(0.5 * math.pi), out=x)
    return x
