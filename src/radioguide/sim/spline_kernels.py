"""Numba kernels of the phantom's tissue height field: a uniform cubic B-spline (internal).

``spline_eval`` returns the height and its gradient at one point; ``spline_eval_many`` maps it
over arrays. The control point ``(j, i)`` sits at ``(x0 + i g, y0 + j g)``; outside the region
where four control points surround a position the height is 0 (the flat table).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__: list[str] = []  # internal module

_FASTMATH = {"contract", "arcp", "reassoc"}  # no "nnan"/"ninf": NaN is written on purpose


@nb.njit(cache=True, inline="always")
def _cubic_weights(s):
    """Cubic B-spline weights of the 4 control points around fraction s, and d/ds of them."""
    s2 = s * s
    s3 = s2 * s
    ms = 1.0 - s
    return (ms * ms * ms * (1.0 / 6.0), (3.0 * s3 - 6.0 * s2 + 4.0) * (1.0 / 6.0),
            (-3.0 * s3 + 3.0 * s2 + 3.0 * s + 1.0) * (1.0 / 6.0), s3 * (1.0 / 6.0),
            -0.5 * ms * ms, 1.5 * s2 - 2.0 * s, -1.5 * s2 + s + 0.5, 0.5 * s2)



@nb.njit(cache=True, inline="always", fastmath=_FASTMATH)
def spline_eval(coef, x0, y0, inv_g, x, y):
    """Height and gradient of the uniform cubic B-spline height field at (x, y)."""
    ny, nx = coef.shape
    u = (x - x0) * inv_g
    v = (y - y0) * inv_g
    if u < 1.0 or v < 1.0 or u >= nx - 2.0 or v >= ny - 2.0:
        return 0.0, 0.0, 0.0
    i0 = int(math.floor(u))
    j0 = int(math.floor(v))
    s = u - i0
    t = v - j0
    wu0, wu1, wu2, wu3, du0, du1, du2, du3 = _cubic_weights(s)
    wv0, wv1, wv2, wv3, dv0, dv1, dv2, dv3 = _cubic_weights(t)
    r0 = coef[j0 - 1]
    r1 = coef[j0]
    r2 = coef[j0 + 1]
    r3 = coef[j0 + 2]
    a0 = wu0 * r0[i0 - 1] + wu1 * r0[i0] + wu2 * r0[i0 + 1] + wu3 * r0[i0 + 2]
    a1 = wu0 * r1[i0 - 1] + wu1 * r1[i0] + wu2 * r1[i0 + 1] + wu3 * r1[i0 + 2]
    a2 = wu0 * r2[i0 - 1] + wu1 * r2[i0] + wu2 * r2[i0 + 1] + wu3 * r2[i0 + 2]
    a3 = wu0 * r3[i0 - 1] + wu1 * r3[i0] + wu2 * r3[i0 + 1] + wu3 * r3[i0 + 2]
    b0 = du0 * r0[i0 - 1] + du1 * r0[i0] + du2 * r0[i0 + 1] + du3 * r0[i0 + 2]
    b1 = du0 * r1[i0 - 1] + du1 * r1[i0] + du2 * r1[i0 + 1] + du3 * r1[i0 + 2]
    b2 = du0 * r2[i0 - 1] + du1 * r2[i0] + du2 * r2[i0 + 1] + du3 * r2[i0 + 2]
    b3 = du0 * r3[i0 - 1] + du1 * r3[i0] + du2 * r3[i0 + 1] + du3 * r3[i0 + 2]
    h = wv0 * a0 + wv1 * a1 + wv2 * a2 + wv3 * a3
    hx = wv0 * b0 + wv1 * b1 + wv2 * b2 + wv3 * b3
    hy = dv0 * a0 + dv1 * a1 + dv2 * a2 + dv3 * a3
    return h, hx * inv_g, hy * inv_g


@nb.njit(parallel=True, cache=True)
def spline_eval_many(coef, x0, y0, inv_g, x, y):
    """Vectorised :func:`spline_eval` over (N,) positions."""
    n = x.shape[0]
    h = np.empty(n)
    hx = np.empty(n)
    hy = np.empty(n)
    for i in nb.prange(n):
        h[i], hx[i], hy[i] = spline_eval(coef, x0, y0, inv_g, x[i], y[i])
    return h, hx, hy
