"""The arc cosine by a polynomial: about 3x numpy's ``arccos`` on float32 arrays, 5e-7 rad off.

numpy's ``arccos`` is not vectorised for float32 on x86-64 (16 ns an element here, against 0.2
ns for a product), and it is most of the cost of a gamma map's source-fit kernel
(:mod:`radioguide.gamma.source_fit`). Hastings' approximation, as given by M. Abramowitz and
I. A. Stegun, *Handbook of Mathematical Functions* (1964), eq. 4.4.46:
``arccos x = sqrt(1 - x) (a0 + a1 x + ... + a7 x^7)`` for ``0 <= x <= 1`` with an error of at
most 2e-8 rad, and ``arccos(-x) = pi - arccos x``: a square root and a Horner scheme, each a
vectorised pass (in float32: at most 4.2e-7 rad off over [-1, 1]).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["arccos_inplace"]

# A&S 4.4.46, a7 first (for Horner's scheme)
_COEFFICIENTS = (-0.0012624911, 0.0066700901, -0.0170881256, 0.0308918810, -0.0501743046,
                 0.0889789874, -0.2145988016, 1.5707963050)


def arccos_inplace(x: NDArray[np.float32]) -> NDArray[np.float32]:
    """``arccos(clip(x, -1, 1))`` in radians, written over ``x`` (float32, any shape).

    Returns:
        ``x``, now holding the angles in [0, pi].
    """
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
