"""Numba shading kernels of the phantom (internal): texture, point light, laser, projector, sensor.

Inputs are the G-buffer of :func:`radioguide.sim.kernels.geometry_pass`; outputs are linear
radiance images, then 8-bit sRGB images.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__: list[str] = []  # internal module


@nb.njit(cache=True, inline="always")
def tex_bilinear(th, tw, fu, fv, mirror):
    if mirror and not (0.0 <= fu < tw and 0.0 <= fv < th):
        pu = 2.0 * tw
        pv = 2.0 * th
        fu = fu - pu * math.floor(fu / pu)
        fv = fv - pv * math.floor(fv / pv)
        if fu >= tw:
            fu = pu - fu
        if fv >= th:
            fv = pv - fv
    fu = min(max(fu - 0.5, 0.0), tw - 1.0)
    fv = min(max(fv - 0.5, 0.0), th - 1.0)
    iu = min(int(fu), tw - 2) if tw > 1 else 0
    iv = min(int(fv), th - 2) if th > 1 else 0
    au = fu - iu
    av = fv - iv
    iu1 = min(iu + 1, tw - 1)
    iv1 = min(iv + 1, th - 1)
    return iu, iv, iu1, iv1, au, av


@nb.njit(cache=True, inline="always")
def point_light(px, py, pz, nx_, ny_, nz_, ox, oy, oz, light, ar, ag, ab, ks, shininess):
    """Lambert + Blinn-Phong radiance at a point.

    The factor 1e4 scales a white surface 100 mm from the light, facing it, to 1.0.
    """
    lx, ly, lz = light[0] - px, light[1] - py, light[2] - pz
    r2 = lx * lx + ly * ly + lz * lz
    rl = math.sqrt(r2)
    lx, ly, lz = lx / rl, ly / rl, lz / rl
    vx, vy, vz = ox - px, oy - py, oz - pz
    rv = math.sqrt(vx * vx + vy * vy + vz * vz)
    vx, vy, vz = vx / rv, vy / rv, vz / rv
    if nx_ * vx + ny_ * vy + nz_ * vz < 0.0:  # seen from behind (a cap seen edge-on)
        nx_, ny_, nz_ = -nx_, -ny_, -nz_
    ndl = nx_ * lx + ny_ * ly + nz_ * lz
    if ndl <= 0.0:
        return 0.0, 0.0, 0.0
    hx, hy, hz = lx + vx, ly + vy, lz + vz
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    ndh = max((nx_ * hx + ny_ * hy + nz_ * hz) / hn, 0.0)
    # the lobe is negligible below ndh = 0.9 for the exponents used (>= 30): skip the pow there
    spec = ks * ndh**shininess if ks > 0.0 and ndh > 0.9 else 0.0
    k = 1.0e4 / r2
    return (ar * ndl + spec) * k, (ag * ndl + spec) * k, (ab * ndl + spec) * k


@nb.njit(cache=True, inline="always")
def bilerp(tex, iv, iu, iv1, iu1, au, av, c):
    return ((1 - au) * (1 - av) * tex[iv, iu, c] + au * (1 - av) * tex[iv, iu1, c]
            + (1 - au) * av * tex[iv1, iu, c] + au * av * tex[iv1, iu1, c])


_MASK64 = 0xFFFFFFFFFFFFFFFF
SRGB_LUT_SIZE = 16384


def srgb_lut() -> np.ndarray:
    """8-bit sRGB codes for linear values ``k / (SRGB_LUT_SIZE - 1)`` (IEC 61966-2-1)."""
    x = np.linspace(0.0, 1.0, SRGB_LUT_SIZE)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1.0 / 2.4) - 0.055)
    return np.clip(np.floor(y * 255.0 + 0.5), 0, 255).astype(np.uint8)


@nb.njit(cache=True, inline="always")
def _splitmix(key):
    z = (key + np.uint64(0x9E3779B97F4A7C15)) & np.uint64(_MASK64)
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & np.uint64(_MASK64)
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & np.uint64(_MASK64)
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True, inline="always")
def _gauss(key):
    """Approximately standard normal: the sum of four 16-bit uniforms from one 64-bit hash."""
    z = _splitmix(key)
    m = np.uint64(0xFFFF)
    acc = (float(z & m) + float((z >> np.uint64(16)) & m) + float((z >> np.uint64(32)) & m)
           + float(z >> np.uint64(48)))
    return (acc / 65535.0 - 2.0) * 1.7320508075688772


@nb.njit(parallel=True, cache=True)
def finish_image(radiance, gain, vignette, shot, read_sigma, seed, lut, out):
    """Exposure, vignetting, Poisson-Gaussian sensor noise, sRGB gamma and 8-bit quantisation.

    Noise comes from a counter-based hash of (seed, pixel, channel), so the output depends only
    on the seed, never on thread scheduling.
    """
    H, W = vignette.shape
    base = np.uint64(seed)
    top = lut.shape[0] - 1
    noisy = shot > 0.0 or read_sigma > 0.0
    for v in nb.prange(H):
        for u in range(W):
            g = gain * vignette[v, u]
            for c in range(3):
                x = radiance[v, u, c] * g
                if noisy:
                    key = base ^ np.uint64((v * W + u) * 3 + c)
                    x += math.sqrt(shot * max(x, 0.0) + read_sigma * read_sigma) * _gauss(key)
                x = min(max(x, 0.0), 1.0)
                out[v, u, c] = lut[int(x * top + 0.5)]


@nb.njit(parallel=True, cache=True)
def shade_laser(rays, R_tc, O, t, part, albedo, tip, axis, s_hit, sigma, halo_sigma, halo_frac,
                color, out):
    """Radiance of the laser spot: a Gaussian beam (core + scattered halo) along the probe axis.

    The irradiance at a tissue point depends on its distance from the beam line, so a tilted
    surface gets the correct elliptical footprint, centred on the axis-surface intersection.
    Only tissue points within a few halo radii of the hit along the beam are lit (the beam stops
    at the first surface it meets).
    """
    H, W = t.shape
    reach = 4.0 * halo_sigma + 2.0
    for v in nb.prange(H):
        for u in range(W):
            for c in range(3):
                out[v, u, c] = 0.0
            if part[v, u] != 1:
                continue
            rx, ry, rz = rays[v, u, 0], rays[v, u, 1], rays[v, u, 2]
            tt = t[v, u]
            wx = O[0] + tt * (R_tc[0, 0] * rx + R_tc[0, 1] * ry + R_tc[0, 2] * rz) - tip[0]
            wy = O[1] + tt * (R_tc[1, 0] * rx + R_tc[1, 1] * ry + R_tc[1, 2] * rz) - tip[1]
            wz = O[2] + tt * (R_tc[2, 0] * rx + R_tc[2, 1] * ry + R_tc[2, 2] * rz) - tip[2]
            s = wx * axis[0] + wy * axis[1] + wz * axis[2]
            if s <= 0.0 or abs(s - s_hit) > reach:
                continue
            d2 = max(wx * wx + wy * wy + wz * wz - s * s, 0.0)
            e = math.exp(-0.5 * d2 / (sigma * sigma)) + halo_frac * math.exp(
                -0.5 * d2 / (halo_sigma * halo_sigma))
            for c in range(3):
                out[v, u, c] = albedo[v, u, c] * color[c] * e


@nb.njit(parallel=True, cache=True)
def projector_lookup(rays, R_tc, O, t, part, normal, R_pt, O_p, K_p, proj_depth, out_u, out_v,
                     out_factor):
    """Where each camera pixel's surface point lands in the projector, and how lit it is.

    ``R_pt`` rotates tissue-frame vectors into the projector frame, ``O_p`` is the projector
    centre in the tissue frame, ``proj_depth`` the projector's own depth map (z, mm). A point is
    lit if it is not behind what the projector sees first (shadow test, 0.3 mm + 1 %).
    ``out_factor`` is cos(incidence) / r^2 (0 in shadow).
    """
    H, W = t.shape
    hp, wp = proj_depth.shape
    for v in nb.prange(H):
        for u in range(W):
            out_u[v, u] = math.nan
            out_v[v, u] = math.nan
            out_factor[v, u] = 0.0
            if part[v, u] == 0:
                continue
            rx, ry, rz = rays[v, u, 0], rays[v, u, 1], rays[v, u, 2]
            tt = t[v, u]
            px = O[0] + tt * (R_tc[0, 0] * rx + R_tc[0, 1] * ry + R_tc[0, 2] * rz)
            py = O[1] + tt * (R_tc[1, 0] * rx + R_tc[1, 1] * ry + R_tc[1, 2] * rz)
            pz = O[2] + tt * (R_tc[2, 0] * rx + R_tc[2, 1] * ry + R_tc[2, 2] * rz)
            qx, qy, qz = px - O_p[0], py - O_p[1], pz - O_p[2]
            cx = R_pt[0, 0] * qx + R_pt[0, 1] * qy + R_pt[0, 2] * qz
            cy = R_pt[1, 0] * qx + R_pt[1, 1] * qy + R_pt[1, 2] * qz
            cz = R_pt[2, 0] * qx + R_pt[2, 1] * qy + R_pt[2, 2] * qz
            if cz <= 0.0:
                continue
            up = K_p[0, 0] * cx / cz + K_p[0, 2]
            vp = K_p[1, 1] * cy / cz + K_p[1, 2]
            iu = int(math.floor(up + 0.5))
            iv = int(math.floor(vp + 0.5))
            if iu < 0 or iv < 0 or iu >= wp or iv >= hp:
                continue
            zmin = proj_depth[iv, iu]
            if zmin <= 0.0 or cz > zmin * 1.01 + 0.3:
                continue
            r2 = qx * qx + qy * qy + qz * qz
            r = math.sqrt(r2)
            cosi = -(normal[v, u, 0] * qx + normal[v, u, 1] * qy + normal[v, u, 2] * qz) / r
            if cosi <= 0.0:
                continue
            out_u[v, u] = up
            out_v[v, u] = vp
            out_factor[v, u] = cosi / r2
