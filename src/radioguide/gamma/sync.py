"""The offset between a gamma probe's readings and the video, fitted from the counts.

A probe unit and a capture chain each add latency, so a reading stamped ``t`` on the video's
clock was counted at ``t - offset``. With the probe passing over a source a few times, the
offset is the one under which the count model best explains the readings from the tracked
poses: for each candidate offset every reading takes the pose at ``t - offset`` (interpolated
between frames), and a point source is fitted as in the gamma map's hot-spot fit
(``counts ~ dwell (B + A K)``, ``K = d0^2/(d+d0)^2 R(theta)``, least squares for the
background ``B`` and amplitude ``A``) over candidate positions on and below the sensed surface.
The offset with the smallest residual wins, refined on a finer grid and by a parabola through
its neighbours. The source itself is the timing event: nothing but the recording is needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.gamma.counts import CountModel
from radioguide.gamma.readings import CountReading

__all__ = ["SyncEstimate", "estimate_count_offset"]

_DEPTHS_MM = (0.0, 5.0, 10.0, 15.0)  # candidate source depths below the sensed surface
_MAX_CANDIDATE_POINTS = 300
_MIN_READINGS = 20


@dataclass(frozen=True)
class SyncEstimate:
    """A fitted probe-to-video offset.

    Attributes:
        offset_s: The offset, s (positive: the readings come late; ``--count-offset-ms``).
        offsets_s: (N,) the offsets tried, s.
        cost: (N,) each one's residual over the best (1 at the best; higher is worse).
        readings: Readings the fit used (those with a tracked pose at every offset tried).
        source_mm: (3,) the fitted source, camera frame, mm.
        contrast: The worst offset's residual over the best: near 1 means the readings did
            not constrain the offset (the probe never passed over a source).
    """

    offset_s: float
    offsets_s: NDArray[np.float64]
    cost: NDArray[np.float64]
    readings: int
    source_mm: NDArray[np.float64]
    contrast: float


def _interpolated_poses(times_s: NDArray[np.float64], T: NDArray[np.float64],
                        at_s: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                            NDArray[np.float64]]:
    """Tip and unit axis at ``at_s``, linear between two tracked frames (NaN elsewhere)."""
    tips, axes = T[:, :3, 3], T[:, :3, 2]
    inside = (at_s >= times_s[0] - 1e-9) & (at_s <= times_s[-1] + 1e-9)
    at_s = np.clip(at_s, times_s[0], times_s[-1])
    j = np.clip(np.searchsorted(times_s, at_s, side="right") - 1, 0, len(times_s) - 2)
    t0, t1 = times_s[j], times_s[j + 1]
    w = ((at_s - t0) / np.maximum(t1 - t0, 1e-9))[:, None]
    tip = (1 - w) * tips[j] + w * tips[j + 1]
    axis = (1 - w) * axes[j] + w * axes[j + 1]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    tip[~inside] = np.nan
    return tip, axis


def _residuals(tip: NDArray[np.float64], axis: NDArray[np.float64],
               candidates: NDArray[np.float64], counts: NDArray[np.float64],
               dwell: NDArray[np.float64], model: CountModel) -> NDArray[np.float64]:
    """(C,) least-squares residual of the best (B, A) for each candidate source."""
    v = candidates[:, None, :] - tip[None]
    d = np.linalg.norm(v, axis=2)
    cos = np.clip(np.einsum("crk,rk->cr", v, axis) / np.maximum(d, 1e-9), -1.0, 1.0)
    k = model.geometric(d) * model.angular_response(np.arccos(cos))
    tk = dwell[None] * k
    s_tt, s_ty = float(dwell @ dwell), float(dwell @ counts)
    s_tk, s_kk, s_ky = tk @ dwell, np.einsum("cr,cr->c", tk, tk), tk @ counts
    det = np.maximum(s_tt * s_kk - s_tk ** 2, 1e-12)
    amp = np.maximum((s_tt * s_ky - s_tk * s_ty) / det, 0.0)
    bg = (s_ty - s_tk * amp) / s_tt
    return np.sum((counts[None] - bg[:, None] * dwell[None] - amp[:, None] * tk) ** 2, axis=1)


def estimate_count_offset(times_s: Sequence[float] | NDArray[np.float64],
                          T_cam_probe: NDArray[np.float64],
                          sensing_mm: NDArray[np.float64], readings: Sequence[CountReading],
                          model: CountModel | None = None,
                          search_s: tuple[float, float] = (-0.5, 0.5),
                          step_s: float = 0.01) -> SyncEstimate:
    """Fit the offset between the readings and the frames.

    Args:
        times_s: (F,) frame times on the video's clock, s (increasing).
        T_cam_probe: (F, 4, 4) the tracked probe poses (NaN where not detected).
        sensing_mm: (F, 3) the sensing points (NaN where none): where sources may be.
        readings: The readings, time-stamped on the video's clock.
        model: The probe's count model.
        search_s: The offsets to search, s.
        step_s: The coarse grid's step, s (refined to a tenth of it around the best).

    Returns:
        The estimate.

    Raises:
        DataError: With too few tracked readings or sensing points to fit.
    """
    model = model or CountModel()
    t = np.asarray(times_s, np.float64)
    T = np.asarray(T_cam_probe, np.float64)
    hits = np.asarray(sensing_mm, np.float64)
    tracked = np.all(np.isfinite(T.reshape(len(T), -1)), axis=1)
    if tracked.sum() < 2:
        raise DataError("the probe was tracked in fewer than two frames: no offset to fit")
    t, T, hits = t[tracked], T[tracked], hits[tracked]
    sensed = np.all(np.isfinite(hits), axis=1)
    if not sensed.any():
        raise DataError("no sensing point in the recording: nowhere to fit a source")
    pick = np.nonzero(sensed)[0]
    pick = pick[np.linspace(0, len(pick) - 1, min(len(pick), _MAX_CANDIDATE_POINTS)).astype(int)]
    axes = T[pick, :3, 2]
    candidates = np.concatenate([hits[pick] + z * axes for z in _DEPTHS_MM])
    r_time = np.array([r.time_s for r in readings], np.float64)
    counts = np.array([r.counts for r in readings], np.float64)
    dwell = np.array([r.dwell_s for r in readings], np.float64)
    # readings with a pose at every offset searched (so each offset is judged on the same)
    gap = np.diff(t)
    big = np.nonzero(gap > 2.5 * np.median(gap))[0]  # the probe lost between these frames
    usable = np.ones(len(readings), bool)
    lo_s, hi_s = r_time - search_s[1], r_time - search_s[0]
    usable &= (lo_s >= t[0] - 1e-9) & (hi_s <= t[-1] + 1e-9)
    for b in big:
        usable &= ~((hi_s > t[b]) & (lo_s < t[b + 1]))
    if usable.sum() < _MIN_READINGS:
        raise DataError(f"only {int(usable.sum())} readings fall within the tracked frames "
                        f"(need {_MIN_READINGS}): record longer, with the probe in view")
    r_time, counts, dwell = r_time[usable], counts[usable], dwell[usable]

    def cost(offset: float) -> tuple[float, int]:
        tip, axis = _interpolated_poses(t, T, r_time - offset)
        sse = _residuals(tip, axis, candidates, counts, dwell, model)
        best = int(np.argmin(sse))
        return float(sse[best]), best

    coarse = np.arange(search_s[0], search_s[1] + 1e-9, step_s)
    coarse_cost = np.array([cost(o)[0] for o in coarse])
    centre = float(coarse[int(np.argmin(coarse_cost))])
    fine = np.arange(centre - step_s, centre + step_s + 1e-9, step_s / 10)
    fine_cost = np.array([cost(o)[0] for o in fine])
    offsets = np.concatenate([coarse, fine])
    costs = np.concatenate([coarse_cost, fine_cost])
    order = np.argsort(offsets)
    offsets, costs = offsets[order], costs[order]
    i = int(np.argmin(fine_cost))
    best = float(fine[i])
    if 0 < i < len(fine) - 1:  # a parabola through the best and its neighbours
        y0, y1, y2 = fine_cost[i - 1:i + 2]
        den = y0 - 2 * y1 + y2
        if den > 0:
            best += 0.5 * (y0 - y2) / den * (step_s / 10)
    source = candidates[cost(best)[1]]
    lowest = float(costs.min())
    return SyncEstimate(best, offsets, costs / lowest, int(usable.sum()), source,
                        float(costs.max() / lowest))
