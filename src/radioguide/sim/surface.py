"""The tissue phantom's surface: a smooth height field with exact ray intersection.

The surface is ``z = h(x, y)`` in the tissue frame (mm; the phantom's base plane is z = 0, +z
up), a uniform cubic B-spline with control-point spacing ``spacing_mm``. It is C2-smooth, so
normals and shading are smooth, and it is zero on a flat border and beyond, which makes the
z = 0 plane the table around the phantom.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import gaussian_filter

from radioguide.errors import ConfigError
from radioguide.sim import kernels, spline_kernels

__all__ = ["TissueSurface", "make_phantom_surface"]

_BORDER_CONTROL_POINTS = 3


@dataclass(frozen=True, eq=False)
class TissueSurface:
    """A B-spline height field.

    Attributes:
        coefficients: (ny, nx) control values in mm; control point (j, i) sits at
            ``(x0 + i * spacing_mm, y0 + j * spacing_mm)``.
        spacing_mm: Control-point spacing in mm.
        x0: x of control point column 0, mm.
        y0: y of control point row 0, mm.
    """

    coefficients: NDArray[np.float64]
    spacing_mm: float
    x0: float
    y0: float

    def __post_init__(self) -> None:
        c = np.ascontiguousarray(self.coefficients, dtype=np.float64)
        if c.ndim != 2 or min(c.shape) < 2 * _BORDER_CONTROL_POINTS + 1:
            raise ConfigError("surface needs a 2D control grid of at least 7 x 7 points")
        if np.any(c < 0) or not np.all(np.isfinite(c)):
            raise ConfigError("surface control values must be finite and non-negative")
        object.__setattr__(self, "coefficients", c)

    @property
    def max_height_mm(self) -> float:
        """An upper bound of h (the largest control value; B-splines are convex combinations)."""
        return float(self.coefficients.max())

    @property
    def max_slope(self) -> float:
        """An upper bound of ``|grad h|`` (the derivative spline's control values bound it)."""
        c = self.coefficients
        gx = np.abs(np.diff(c, axis=1)).max() / self.spacing_mm
        gy = np.abs(np.diff(c, axis=0)).max() / self.spacing_mm
        return float(np.hypot(gx, gy))

    @property
    def extent_mm(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the area where the spline is defined."""
        ny, nx = self.coefficients.shape
        g = self.spacing_mm
        return (self.x0 + g, self.x0 + (nx - 3) * g, self.y0 + g, self.y0 + (ny - 3) * g)

    def knots(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Knot vectors ``(tx, ty)`` for an independent evaluation with ``scipy.interpolate``.

        ``scipy.interpolate.NdBSpline((tx, ty), coefficients.T, 3)`` evaluates the same surface
        inside :attr:`extent_mm`.
        """
        ny, nx = self.coefficients.shape
        g = self.spacing_mm
        return (self.x0 + g * np.arange(-2, nx + 2), self.y0 + g * np.arange(-2, ny + 2))

    def height(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Surface height at tissue-frame positions.

        Args:
            x: (...,) x in mm.
            y: (...,) y in mm, broadcastable with ``x``.

        Returns:
            (...,) height z in mm.
        """
        return self.height_and_gradient(x, y)[0]

    def height_and_gradient(self, x: ArrayLike, y: ArrayLike
                            ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                       NDArray[np.float64]]:
        """Height and its partial derivatives ``(h, dh/dx, dh/dy)`` (mm, unitless, unitless)."""
        xb, yb = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                     np.asarray(y, dtype=np.float64))
        h, hx, hy = spline_kernels.spline_eval_many(self.coefficients, self.x0, self.y0,
                                             1.0 / self.spacing_mm, xb.ravel(), yb.ravel())
        return h.reshape(xb.shape), hx.reshape(xb.shape), hy.reshape(xb.shape)

    def normal(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Unit upward surface normal, (..., 3)."""
        _, hx, hy = self.height_and_gradient(x, y)
        n = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def intersect_ray(self, origin: ArrayLike, direction: ArrayLike, t_min: float = 1e-9
                      ) -> float:
        """First intersection of the ray ``origin + t * direction`` (t > t_min) with the surface.

        Args:
            origin: (3,) ray origin in the tissue frame, mm.
            direction: (3,) ray direction (any length; t is in units of it).
            t_min: Smallest accepted ray parameter.

        Returns:
            The ray parameter t of the hit, or NaN when the ray misses.
        """
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(direction, dtype=np.float64)
        t = kernels.tissue_march(o[0], o[1], o[2], d[0], d[1], d[2], t_min, self.coefficients,
                                 self.x0, self.y0, 1.0 / self.spacing_mm, self.max_height_mm,
                                 self.max_slope)
        return float(t) if t >= 0.0 else float("nan")


def make_phantom_surface(size_mm: tuple[float, float] = (300.0, 210.0), relief_mm: float = 30.0,
                         spacing_mm: float = 2.0, seed: int = 0) -> TissueSurface:
    """A silicone-phantom-like tissue surface: organ-scale lobes with finer undulation.

    The surface spans ``[0, size_x] x [0, size_y]`` mm, rises smoothly from its flat border to
    lobes of about ``relief_mm`` and carries millimetre-scale undulation, like the hand-made
    30 x 21 cm phantom of thesis chapter 7.

    Args:
        size_mm: ``(size_x, size_y)`` of the phantom in mm.
        relief_mm: Height of the tallest lobe in mm.
        spacing_mm: B-spline control spacing in mm (smaller = finer detail, slower).
        seed: Random seed.

    Returns:
        The surface.
    """
    sx, sy = float(size_mm[0]), float(size_mm[1])
    if sx <= 0 or sy <= 0 or relief_mm < 0 or spacing_mm <= 0:
        raise ConfigError("phantom size, spacing must be positive and relief non-negative")
    rng = np.random.default_rng(seed)
    b = _BORDER_CONTROL_POINTS
    nx = int(np.ceil(sx / spacing_mm)) + 1 + 2 * b
    ny = int(np.ceil(sy / spacing_mm)) + 1 + 2 * b
    x0 = -b * spacing_mm
    y0 = -b * spacing_mm
    X, Y = np.meshgrid(x0 + spacing_mm * np.arange(nx), y0 + spacing_mm * np.arange(ny))
    h = np.zeros_like(X)
    for _ in range(5):  # organ-scale lobes
        cx, cy = rng.uniform(0.2, 0.8) * sx, rng.uniform(0.2, 0.8) * sy
        a, c = rng.uniform(0.12, 0.3) * sx, rng.uniform(0.15, 0.35) * sy
        ang = rng.uniform(0, np.pi)
        dx, dy = X - cx, Y - cy
        u = (np.cos(ang) * dx + np.sin(ang) * dy) / a
        v = (-np.sin(ang) * dx + np.cos(ang) * dy) / c
        h += rng.uniform(0.4, 1.0) * np.exp(-0.5 * (u * u + v * v))
    h = h / max(h.max(), 1e-9)
    fine = gaussian_filter(rng.standard_normal(X.shape), sigma=4.0 / spacing_mm)
    fine /= max(np.abs(fine).max(), 1e-9)
    h = relief_mm * np.clip(h + 0.08 * fine, 0.0, None)
    # Taper to the flat border over 12 mm, so the surface meets the table smoothly.
    dist = np.minimum.reduce([X, sx - X, Y, sy - Y])
    w = np.clip(dist / 12.0, 0.0, 1.0)
    h *= w * w * (3.0 - 2.0 * w)
    h[:b + 1, :] = 0.0
    h[-(b + 1):, :] = 0.0
    h[:, :b + 1] = 0.0
    h[:, -(b + 1):] = 0.0
    return TissueSurface(coefficients=np.clip(h, 0.0, None), spacing_mm=spacing_mm, x0=x0, y0=y0)
