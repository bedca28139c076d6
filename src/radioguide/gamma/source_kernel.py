"""The count model's kernel over a hot spot's readings, and the least squares of a source fit.

The numerical core of :class:`~radioguide.gamma.source_fit.SourceFit` (a mixin over the map's
cells and readings): for candidate point sources below surface cells, the kernel
``d0^2/(d+d0)^2 R(theta) exp(-mu path)`` towards every reading taken part, from matrix products
of augmented rows in float32, and the least-squares fit of ``counts ~ dwell (B + A K)`` per
candidate.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.counts import CountModel
from radioguide.gamma.reading_log import ReadingLog
from radioguide.utils.fast_arccos import arccos_inplace

__all__ = ["SourceKernel"]

# other sources fitted at the same time at fixed places: (M, 3) sources and the surface points
# above them, mm
Others = tuple[NDArray[np.float64], NDArray[np.float64]]

_DEPTHS_MM = (0.0, 4.0, 8.0, 12.0)  # candidate source depths below the surface
# a fit's kernel is computed this many entries at a time, at most: its arrays then stay in the
# CPU's cache (a 696 x 400 fit took 2.5 ms in one piece, 1.3 ms in pieces of 65 536)
_KERNEL_ENTRIES = 65_536


class _ReadingRows(NamedTuple):
    """Some readings' rows for the kernel's matrix products (float32, about their tips' mean)."""

    centre: NDArray[np.float64]  # (3,) the tips' mean, mm
    distance: NDArray[np.float32]  # (5, R) [-2 t, 1, |t|^2]
    axial: NDArray[np.float32]  # (4, R) [a, -t.a]
    normal: NDArray[np.float32]  # (4, R) [1, t]


class SourceKernel:
    """The kernel and least squares over a map's cells and readings (mixed into ``SourceFit``).

    Attributes:
        points: (rows, cols, 3) the cells' surface points, reference frame, mm (NaN: unknown).
        normals: (rows, cols, 3) their outward unit normals.
        model: The probe's count model.
    """

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    model: CountModel
    _readings: ReadingLog

    def _rows(self, near: NDArray[np.bool_] | NDArray[np.intp]) -> _ReadingRows:
        """Some readings' rows for :meth:`_kernel` (``near``: a mask or indices)."""
        f4 = np.float32
        tips = self._readings.tips[near]
        axes = self._readings.axes[near].astype(f4)
        centre = tips.mean(axis=0) if len(tips) else np.zeros(3)
        tip = (tips - centre).astype(f4)
        ones = np.ones((len(tip), 1), f4)
        return _ReadingRows(
            centre,
            np.ascontiguousarray(np.hstack([f4(-2.0) * tip, ones,
                                            (tip * tip).sum(axis=1, keepdims=True)]).T),
            np.ascontiguousarray(np.hstack([axes, -(tip * axes).sum(axis=1, keepdims=True)]).T),
            np.ascontiguousarray(np.hstack([ones, tip]).T))

    def _kernel(self, sources: NDArray[np.float64], rows: _ReadingRows,
                surface: NDArray[np.float64] | None = None) -> NDArray[np.float32]:
        """(S, R) count-model kernel ``d0^2/(d+d0)^2 R(theta) exp(-mu path)`` for R readings.

        ``rows``: the readings (:meth:`_rows`). ``surface`` (S, 3): the surface point
        straight above each source along the tissue's normal (None: no attenuation); the
        tissue path towards a tip is the depth over the cosine to that normal (at least 0.2),
        as the count model has it: on an oblique scan it changes with the probe's pose (by
        ~10 % for a source 5 mm deep seen 70 degrees from the normal), so it moves the fitted
        place, not only ``A``. Distances, axial and normal components are each one matrix
        product of augmented rows (``|s - t|^2 = [s, |s|^2, 1] . [-2 t, 1, |t|^2]``,
        ``(s - t).a = [s, 1] . [a, -t.a]``), in float32 about the tips' mean (relative error
        ~1e-6, far below the counts' Poisson noise), and the rest is done in place.
        """
        f4 = np.float32
        src = (sources - rows.centre).astype(f4)
        ones = np.ones((len(src), 1), f4)
        dist = np.hstack([src, (src * src).sum(axis=1, keepdims=True), ones]) @ rows.distance
        np.sqrt(np.maximum(dist, f4(0.0), out=dist), out=dist)
        inv_dist = np.reciprocal(np.maximum(dist, f4(1e-9)))
        # the exponent: -theta^2 / (2 sigma^2), and the tissue path's -mu depth / cos_n
        expo = np.hstack([src, ones]) @ rows.axial
        expo *= inv_dist
        arccos_inplace(expo)  # numpy's where vectorised, else a polynomial (fast_arccos)
        np.square(expo, out=expo)
        expo *= f4(-0.5 / self.model.sigma_rad ** 2)
        if surface is not None and self.model.mu_per_mm > 0:
            up = (surface - sources).astype(f4)  # depth times the outward normal
            depth = np.linalg.norm(up, axis=1)
            unit = up / np.maximum(depth, f4(1e-9))[:, None]  # zero for a source on the surface
            # cos_n = (t - s).n / d; the path's term -mu depth / max(cos_n, 0.2)
            cos_n = np.hstack([-(src * unit).sum(axis=1, keepdims=True), unit]) @ rows.normal
            cos_n *= inv_dist
            np.reciprocal(np.maximum(cos_n, f4(0.2), out=cos_n), out=cos_n)
            cos_n *= (f4(-self.model.mu_per_mm) * depth)[:, None]
            expo += cos_n
        kernel = np.exp(expo, out=expo)
        dist += f4(self.model.d0_mm)
        np.square(dist, out=dist)
        kernel *= f4(self.model.d0_mm ** 2)
        kernel /= dist
        return kernel

    def _fit(self, flat: NDArray[np.intp], near: NDArray[np.intp], c: NDArray[np.float64],
             t: NDArray[np.float64], depths: tuple[float, ...] = _DEPTHS_MM,
             others: Others | None = None
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Least-squares fits of point sources below cells to readings (see :meth:`_locate`).

        ``others``: sources fitted at the same time at fixed places, each with a free
        amplitude (:meth:`_least_squares`).

        Returns:
            (D, C) residual sums of squares and amplitudes, per depth (mm) and cell.
        """
        cand = self.points.reshape(-1, 3)[flat]
        inward = -self.normals.reshape(-1, 3)[flat]
        sources = np.concatenate([cand + z * inward for z in depths])
        tops = np.tile(cand, (len(depths), 1))
        sse, amp = np.zeros(len(sources)), np.zeros(len(sources))
        rows = self._rows(near)
        basis = self._fixed(others, rows, t)
        block = max(1, _KERNEL_ENTRIES // max(len(near), 1))
        for i in range(0, len(sources), block):
            part = slice(i, i + block)
            sse[part], amp[part] = self._least_squares(
                self._kernel(sources[part], rows, tops[part]), c, t, basis)
        shape = (len(depths), len(flat))
        return sse.reshape(shape), amp.reshape(shape)

    def _fixed(self, others: Others | None, rows: _ReadingRows, t: NDArray[np.float64]
               ) -> NDArray[np.float64] | None:
        """The fixed terms' basis for :meth:`_least_squares`, with ``others`` (None: none).

        ``others``: sources (M, 3) and the surface points above them; ``t``: (R,) the
        readings' dwell times, s.
        """
        if others is None or not len(others[0]):
            return None
        return self.fixed_basis(t, np.asarray(self._kernel(others[0], rows, others[1]),
                                              np.float64).T)

    @staticmethod
    def fixed_basis(t: NDArray[np.float64], kernels: NDArray[np.float64]) -> NDArray[np.float64]:
        """(R, r) an orthonormal basis of the background's and M fixed sources' columns.

        The columns ``t`` and ``t K_j`` for kernels (R, M); those the others make up to 1e-9
        of the largest singular value are left out.
        """
        design = np.column_stack([t, t[:, None] * kernels])
        u, singular, _ = np.linalg.svd(design, full_matrices=False)
        return u[:, singular > 1e-9 * singular[0]]

    @staticmethod
    def _least_squares(k: NDArray[np.floating], c: NDArray[np.float64], t: NDArray[np.float64],
                       basis: NDArray[np.float64] | None = None
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(S,) SSE and amplitudes of ``counts ~ t B + t K A`` per source, kernels ``k`` (S, R).

        With ``basis`` (:meth:`fixed_basis` of M other sources' kernels at fixed places):
        ``counts ~ t B + t K A + sum_j t K_j A_j``, each ``A_j`` free; those terms are projected
        out (Frisch-Waugh-Lovell: the SSE and ``A`` of the full model from the counts and each
        candidate's column less their parts in the basis's span).
        """
        k = np.asarray(k, np.float64)
        if basis is not None:
            along = basis.T @ c
            x = k * t
            xq = x @ basis
            s_xx = np.maximum((x * x).sum(axis=1) - (xq * xq).sum(axis=1), 1e-12)
            s_xy = x @ c - xq @ along
            s_yy = float(c @ c - along @ along)
            amp = np.maximum(s_xy / s_xx, 0.0)
            return np.maximum(s_yy - 2.0 * amp * s_xy + amp * amp * s_xx, 0.0), amp
        # least squares for (B, A) per candidate: counts ~ t B + t K A (2 x 2 normal equations)
        # from sums in float64 (the SSE from them too: it cancels ~25x, far within float64)
        tt = t * t
        s_tt, s_ty, s_yy = float(t @ t), float(t @ c), float(c @ c)
        s_tk = k @ tt
        s_kk = (k * k) @ tt
        s_ky = k @ (t * c)
        det = np.maximum(s_tt * s_kk - s_tk ** 2, 1e-12)
        amp = np.maximum((s_tt * s_ky - s_tk * s_ty) / det, 0.0)
        bgr = (s_ty - s_tk * amp) / s_tt
        sse = (s_yy + bgr * bgr * s_tt + amp * amp * s_kk - 2.0 * bgr * s_ty
               - 2.0 * amp * s_ky + 2.0 * amp * bgr * s_tk)
        sse = np.maximum(sse, 0.0)
        return sse, amp
