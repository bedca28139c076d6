"""Where the probe axis meets the tissue: the sensing area's centre (thesis ch. 3).

Two methods:

- **ray march** over a depth map: the axis ray from the tip is sampled every fraction of a
  millimetre, each sample projected into the left image and compared with the depth there
  (bilinear, only between four known pixels). The first change of sign of
  ``z_ray - z_surface`` is refined by bisection; a change across a depth discontinuity (the ray
  passing behind an occluding tool) is not a crossing and the march goes on.
- **point cloud** (the thesis's method for its SfM cloud): among the points within a radius of
  the axis line and beyond the tip, the nearest cluster along the axis gives the distance.

The uncertainty is first-order propagation of the tip, axis-direction and depth errors through
the local tangent plane of the surface.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radioguide.geometry.stereo import StereoRig
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = [
    "PoseUncertainty",
    "SensingResult",
    "intersect_point_cloud",
    "intersect_surface",
    "march_ray",
    "march_rays",
]

_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class PoseUncertainty:
    """1-sigma errors fed into the sensing point's uncertainty.

    Attributes:
        tip_mm: Tip position error (isotropic), mm.
        axis_deg: Axis direction error, degrees.
        depth_mm: Surface depth error, mm.
    """

    tip_mm: float = 0.3
    axis_deg: float = 0.3
    depth_mm: float = 1.0


@dataclass
class SensingResult:
    """The sensing point for one pose.

    Attributes:
        found: Whether the axis meets the surface.
        point_mm: (3,) the point in the left camera frame (NaN when not found).
        pixel_left: (2,) its left-image pixel (NaN likewise).
        pixel_right: (2,) its right-image pixel (NaN without a rig or when not found).
        distance_mm: Tip-to-surface distance along the axis (NaN).
        uncertainty_mm: 1-sigma 3D uncertainty of the point (NaN).
        method: ``"ray"`` or ``"cloud"``.
        reason: Why nothing was found (empty when found).
    """

    found: bool
    point_mm: NDArray[np.float64] = field(default_factory=lambda: np.array(_NAN3))
    pixel_left: NDArray[np.float64] = field(default_factory=lambda: np.full(2, np.nan))
    pixel_right: NDArray[np.float64] = field(default_factory=lambda: np.full(2, np.nan))
    distance_mm: float = math.nan
    uncertainty_mm: float = math.nan
    method: str = "ray"
    reason: str = ""

    def to_json(self) -> dict[str, object]:
        """Plain values for a JSON line (NaN kept; the writer turns it into null)."""
        return {"found": self.found, "point_mm": self.point_mm.tolist(),
                "pixel_left": self.pixel_left.tolist(), "pixel_right": self.pixel_right.tolist(),
                "distance_mm": self.distance_mm, "uncertainty_mm": self.uncertainty_mm,
                "method": self.method, "reason": self.reason}


def _bilinear(depth: NDArray[np.float32], px: NDArray[np.float64]) -> NDArray[np.float64]:
    """Depth at sub-pixel positions; NaN unless all four neighbours are known and continuous.

    Interpolating across a depth edge (a tool in front of the tissue) would invent a surface
    between them: four neighbours that differ by more than 3 mm or 5 % are an edge.
    """
    h, w = depth.shape
    out = np.full(len(px), np.nan)
    ok = np.all(np.isfinite(px), axis=1)
    ok &= (px[:, 0] >= 0) & (px[:, 0] <= w - 1) & (px[:, 1] >= 0) & (px[:, 1] <= h - 1)
    if not ok.any():
        return out
    x, y = px[ok, 0], px[ok, 1]
    x0 = np.minimum(np.floor(x).astype(np.intp), w - 2)
    y0 = np.minimum(np.floor(y).astype(np.intp), h - 2)
    fx, fy = x - x0, y - y0
    d00, d01 = depth[y0, x0], depth[y0, x0 + 1]
    d10, d11 = depth[y0 + 1, x0], depth[y0 + 1, x0 + 1]
    val = (d00 * (1 - fx) * (1 - fy) + d01 * fx * (1 - fy) + d10 * (1 - fx) * fy + d11 * fx * fy)
    lo = np.minimum(np.minimum(d00, d01), np.minimum(d10, d11))
    hi = np.maximum(np.maximum(d00, d01), np.maximum(d10, d11))
    known = (lo > 0) & (hi - lo <= np.maximum(3.0, 0.05 * hi))
    out[np.nonzero(ok)[0][known]] = val[known]
    return out


_ROOT_TOL_MM = 1e-4  # a crossing is refined until it moves less than this
_ROOT_STEPS = 6  # at most this many refinements (2-3 on a smooth surface)


def _bracketed_root(f: Callable[[NDArray[np.float64], NDArray[np.bool_]], NDArray[np.float64]],
                    lo: NDArray[np.float64], hi: NDArray[np.float64], f_lo: NDArray[np.float64],
                    f_hi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Roots of ``f`` in brackets ``[lo, hi]`` with ``f_lo < 0 <= f_hi``, all at once.

    The Illinois variant of regula falsi (M. Dowell and P. Jarratt, "A modified regula falsi
    method for computing the root of an equation", BIT 11, 1971): the secant of the bracket,
    the side kept twice in a row weighted down by half, so a curved ``f`` does not hold one
    end still. A bracket whose ``f`` is unknown at the new point stays where it is.

    Args:
        f: ``f(t, live)``, the function at ``t`` (M,) for the brackets where ``live`` (K,).
        lo: (K,) the brackets' lower ends.
        hi: (K,) their upper ends.
        f_lo: (K,) ``f`` at ``lo`` (negative).
        f_hi: (K,) ``f`` at ``hi`` (not negative).

    Returns:
        (K,) the roots.
    """
    lo, hi, f_lo, f_hi = (np.array(a, dtype=np.float64) for a in (lo, hi, f_lo, f_hi))
    root = lo - f_lo * (hi - lo) / (f_hi - f_lo)
    live = np.ones(len(lo), bool)
    kept = np.zeros(len(lo), np.int8)  # +1: lo kept last time, -1: hi kept
    for _ in range(_ROOT_STEPS):
        if not live.any():
            break
        f_new = np.full(len(lo), np.nan)
        f_new[live] = f(root[live], live)
        live &= np.isfinite(f_new)
        below, above = live & (f_new < 0), live & (f_new >= 0)
        lo[below], f_lo[below] = root[below], f_new[below]
        hi[above], f_hi[above] = root[above], f_new[above]
        f_hi[below & (kept == -1)] *= 0.5
        f_lo[above & (kept == 1)] *= 0.5
        kept = np.where(below, -1, np.where(above, 1, kept)).astype(np.int8)
        new = np.where(live, lo - f_lo * (hi - lo) / (f_hi - f_lo), root)
        live &= np.abs(new - root) > _ROOT_TOL_MM
        root = new
    return root


def _at_rays(f_at: Callable[[NDArray[np.float64], NDArray[np.intp]], NDArray[np.float64]],
             rays: NDArray[np.intp], tt: NDArray[np.float64], live: NDArray[np.bool_]
             ) -> NDArray[np.float64]:
    """``f_at`` at ``tt`` along the ``live`` ones of ``rays``."""
    return f_at(tt, rays[live])


def march_rays(surface: SurfaceEstimate, origin: ArrayLike, directions: ArrayLike,
               max_distance_mm: float = 150.0, step_mm: float = 0.25, start_mm: float = 0.5,
               passes: int = 3) -> NDArray[np.float64]:
    """Distances along rays from one origin to the surface (all rays at once).

    Each ray is sampled every ``step_mm``; its first change of sign of ``z - depth`` between
    two known samples is refined by bisection and kept if the residual there is small (a
    surface); a large residual is a depth edge (a tool in front) and the next change is tried,
    up to ``passes`` of them.

    Args:
        surface: The depth map.
        origin: (3,) common origin, left camera frame, mm.
        directions: (K, 3) unit directions.
        max_distance_mm: Farthest distance searched.
        step_mm: Sampling step.
        start_mm: First sample.
        passes: Crossings tried per ray.

    Returns:
        (K,) distances, NaN where a ray meets no surface.
    """
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    k = len(d)
    t = np.arange(start_mm, max_distance_mm + step_mm, step_mm)
    # beyond the surface's farthest depth no sample is below it, so no crossing starts there:
    # those samples are not looked up (the sample after the last one below still is)
    deepest = float(surface.depth.max())
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lim = np.where(d[:, 2] > 0, (deepest - o[2]) / d[:, 2],
                         np.where(o[2] < deepest, np.inf, -np.inf))
    near = t[None] <= t_lim[:, None] + step_mm  # (K, T)
    t = t[:max(int(np.flatnonzero(near.any(axis=0)).max(initial=0)) + 1, 2)]
    near = near[:, :len(t)]
    cam = surface.camera

    def f_at(tt: NDArray[np.float64], rays: NDArray[np.intp]) -> NDArray[np.float64]:
        p = o + tt[..., None] * d[rays].reshape(*([len(rays)] + [1] * (tt.ndim - 1)), 3)
        return (p[..., 2] - _bilinear(surface.depth, cam.project(p.reshape(-1, 3)))
                .reshape(p.shape[:-1]))

    f = np.full((k, len(t)), np.nan)
    ray_of, sample_of = np.nonzero(near)
    f[ray_of, sample_of] = f_at(t[sample_of], ray_of)
    crossing = np.isfinite(f[:, :-1]) & np.isfinite(f[:, 1:]) & (f[:, :-1] < 0) & (f[:, 1:] >= 0)
    out = np.full(k, np.nan)
    start = np.zeros(k, np.intp)
    for _ in range(passes):
        masked = crossing & (np.arange(len(t) - 1)[None] >= start[:, None])
        has = masked.any(axis=1) & np.isnan(out)
        if not has.any():
            break
        rays = np.nonzero(has)[0]
        idx = np.argmax(masked[rays], axis=1)
        root = _bracketed_root(partial(_at_rays, f_at, rays), t[idx], t[idx + 1],
                               f[rays, idx], f[rays, idx + 1])
        z = o[2] + root * d[rays, 2]
        ok = np.abs(f_at(root, rays)) <= np.maximum(1.0, 0.02 * z)  # a surface, not an edge
        out[rays[ok]] = root[ok]
        start[rays] = idx + 1
    return out


def march_ray(surface: SurfaceEstimate, origin: ArrayLike, direction: ArrayLike,
              max_distance_mm: float = 150.0, step_mm: float = 0.25, start_mm: float = 0.5
              ) -> tuple[float, str]:
    """Distance along a ray to the surface.

    Args:
        surface: The depth map.
        origin: (3,) ray origin in the left camera frame, mm.
        direction: (3,) ray direction (normalised here).
        max_distance_mm: Farthest distance searched.
        step_mm: Sampling step along the ray.
        start_mm: First sample (skips the probe's own front face).

    Returns:
        ``(t, reason)``: the distance (NaN when not found) and, when not found, why.
    """
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(d))
    if not (np.all(np.isfinite(o)) and np.isfinite(norm) and norm > 0):
        return math.nan, "no pose"
    d = d / norm
    root = float(march_rays(surface, o, d[None], max_distance_mm, step_mm, start_mm)[0])
    if math.isfinite(root):
        return root, ""
    # no surface: sample the ray again to say why
    t = np.arange(start_mm, max_distance_mm + step_mm, step_mm)
    pts = o + t[:, None] * d
    px = surface.camera.project(pts)
    f = pts[:, 2] - _bilinear(surface.depth, px)
    inside = surface.camera.in_image(px)
    known = np.isfinite(f)
    if not inside.any():
        return math.nan, "the axis leaves the image before meeting the surface"
    # no crossing: tell a hole from an axis that misses the surface
    seen = known & inside
    if seen.any() and np.all(f[seen] < 0) and f[seen][-1] <= f[seen][0]:
        return math.nan, "the axis points away from the surface"
    gaps = inside & ~known
    if gaps.any() and seen.any():
        first_gap = t[np.argmax(gaps)]
        if np.any(seen & (t < first_gap)) and f[seen & (t < first_gap)][-1] < 0:
            return math.nan, "a hole in the depth map under the axis"
    if not seen.any():
        return math.nan, "a hole in the depth map under the axis (no depth along it)"
    return math.nan, f"no surface within {max_distance_mm:.0f} mm of the tip"


def _surface_normal(surface: SurfaceEstimate, pixel: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit normal of the depth map's surface around a pixel (plane fit, towards the camera)."""
    h, w = surface.depth.shape
    u, v = int(round(pixel[0])), int(round(pixel[1]))
    r = 3
    us, vs = np.meshgrid(np.arange(max(0, u - r), min(w, u + r + 1)),
                         np.arange(max(0, v - r), min(h, v + r + 1)))
    z = surface.depth[vs, us]
    ok = z > 0
    if ok.sum() < 6:
        return np.array([0.0, 0.0, -1.0])
    pts = surface.camera.backproject(np.column_stack([us[ok], vs[ok]]), z[ok])
    centred = pts - pts.mean(0)
    n = np.linalg.svd(centred, full_matrices=False)[2][-1]
    return -n if n[2] > 0 else n


def _uncertainty(point: NDArray, t: float, axis: NDArray, normal: NDArray,
                 sigma: PoseUncertainty) -> float:
    """1-sigma 3D error of the point (first order, independent isotropic errors).

    The point ``p = tip + t a`` on the plane ``n . p = c`` moves by
    ``(I - a n^T / (n . a)) (d_tip + t d_a) + a d_c / (n . a)``; a depth error moves the plane
    along the optical axis by ``d_z``, i.e. ``d_c = n_z d_z``.
    """
    na = float(normal @ axis)
    if abs(na) < 1e-3:
        return math.inf
    J = np.eye(3) - np.outer(axis, normal) / na
    s_ang = math.radians(sigma.axis_deg)
    perp = np.eye(3) - np.outer(axis, axis)
    cov = (sigma.tip_mm ** 2) * J @ J.T + (t * s_ang) ** 2 * J @ perp @ J.T
    cov += np.outer(axis, axis) * (normal[2] * sigma.depth_mm / na) ** 2
    return float(np.sqrt(np.trace(cov)))


def _finish(point: NDArray[np.float64], tip: NDArray, axis: NDArray, t: float,
            surface: SurfaceEstimate | None, rig: StereoRig | None,
            sigma: PoseUncertainty, method: str, normal: NDArray | None = None) -> SensingResult:
    cam = rig.left if rig is not None else surface.camera if surface is not None else None
    px_l = cam.project(point) if cam is not None else np.full(2, np.nan)
    px_r = np.full(2, np.nan)
    if rig is not None:
        px_r = rig.right.project(rig.R @ point + rig.T)
    if normal is None:
        normal = (_surface_normal(surface, px_l) if surface is not None
                  else np.array([0.0, 0.0, -1.0]))
    unc = _uncertainty(point, t, axis, normal, sigma)
    return SensingResult(True, point, px_l, px_r, float(t), unc, method)


def intersect_surface(surface: SurfaceEstimate, tip_mm: ArrayLike, axis_dir: ArrayLike,
                      rig: StereoRig | None = None, sigma: PoseUncertainty | None = None,
                      max_distance_mm: float = 150.0) -> SensingResult:
    """The sensing point by marching the axis over a depth map.

    Args:
        surface: Depth map in the left camera.
        tip_mm: (3,) probe tip in the left camera frame.
        axis_dir: (3,) probe axis (towards the tissue).
        rig: Optional stereo rig, for the right-image pixel.
        sigma: Errors behind the uncertainty.
        max_distance_mm: Farthest distance searched.

    Returns:
        The result; ``found`` False with a reason on a miss (never raises on geometry).
    """
    tip = np.asarray(tip_mm, dtype=np.float64).reshape(3)
    axis = np.asarray(axis_dir, dtype=np.float64).reshape(3)
    t, reason = march_ray(surface, tip, axis, max_distance_mm)
    if not math.isfinite(t):
        return SensingResult(False, reason=reason)
    axis = axis / np.linalg.norm(axis)
    return _finish(tip + t * axis, tip, axis, t, surface, rig, sigma or PoseUncertainty(), "ray")


def intersect_point_cloud(points_mm: ArrayLike, tip_mm: ArrayLike, axis_dir: ArrayLike,
                          radius_mm: float = 1.0, cluster_mm: float = 2.0, min_points: int = 5,
                          rig: StereoRig | None = None, sigma: PoseUncertainty | None = None,
                          surface: SurfaceEstimate | None = None) -> SensingResult:
    """The sensing point from a point cloud (thesis ch. 3): nearest points around the axis.

    Args:
        points_mm: (N, 3) surface points in the left camera frame.
        tip_mm: (3,) probe tip.
        axis_dir: (3,) probe axis (towards the tissue).
        radius_mm: Points within this distance of the axis line count.
        cluster_mm: The first cluster along the axis spans this much, or twice
            ``radius_mm`` where that is more (a surface tilted 45 degrees to the axis spreads
            the points within the radius over that much).
        min_points: Points the cluster needs (fewer, nearer ones are taken as noise).
        rig: Optional stereo rig (for the pixels).
        sigma: Errors behind the uncertainty.
        surface: Optional depth map giving the camera when no rig is given.

    Returns:
        The result (``found`` False when no point lies near the axis beyond the tip).
    """
    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    tip = np.asarray(tip_mm, dtype=np.float64).reshape(3)
    axis = np.asarray(axis_dir, dtype=np.float64).reshape(3)
    if not (np.all(np.isfinite(tip)) and np.all(np.isfinite(axis))) or len(pts) == 0:
        return SensingResult(False, method="cloud", reason="no pose" if len(pts) else
                             "empty point cloud")
    axis = axis / np.linalg.norm(axis)
    rel = pts - tip
    t = rel @ axis
    dist = np.linalg.norm(rel - t[:, None] * axis, axis=1)
    near = (t > 0.5) & (dist <= radius_mm)
    if not near.any():
        return SensingResult(False, method="cloud",
                             reason=f"no surface point within {radius_mm} mm of the axis")
    tn, pn = t[near], pts[near]
    order = np.argsort(tn)
    tn, pn = tn[order], pn[order]
    # the first cluster along the axis with enough points (stray points in front are noise)
    span = max(cluster_mm, 2.0 * radius_mm)
    ends = np.searchsorted(tn, tn + span, side="right")
    dense = np.nonzero(ends - np.arange(len(tn)) >= min(min_points, len(tn)))[0]
    if len(dense) == 0:  # points near the axis, but spread along it: no surface crossing
        return SensingResult(False, method="cloud",
                             reason=f"the {len(tn)} points near the axis spread along it: no "
                                    f"{min(min_points, len(tn))} of them within {span:g} mm")
    start = int(dense[0])
    first = slice(start, int(ends[start]))
    t_hit = float(np.median(tn[first]))
    cluster = pn[first]
    normal = None
    if len(cluster) >= 3:
        n = np.linalg.svd(cluster - cluster.mean(0), full_matrices=False)[2][-1]
        normal = -n if n @ axis > 0 else n
    return _finish(tip + t_hit * axis, tip, axis, t_hit, surface, rig,
                   sigma or PoseUncertainty(), "cloud", normal)
