"""Numba kernels of the phantom's ray caster (internal).

Everything here works in the tissue frame (mm). A camera ray is ``X(t) = O + t * D`` with ``D``
the camera-frame direction ``(x/z, y/z, 1)`` rotated into the tissue frame, so the ray parameter
``t`` *is* the camera depth z. Exactness comes from solving every intersection to machine
precision: the tissue is a uniform cubic B-spline height field ``z = h(x, y)`` intersected by a
safeguarded Newton iteration, the tools are capped cylinders intersected in closed form.

Part ids: 0 nothing, 1 tissue, 2 probe body, 3 probe front face, 4 cable, 5 grasper.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from radioguide.sim.shading_kernels import bilerp, point_light, tex_bilinear
from radioguide.sim.spline_kernels import _FASTMATH, spline_eval

__all__: list[str] = []  # internal module

PART_NONE, PART_TISSUE, PART_PROBE_BODY, PART_PROBE_FACE, PART_CABLE, PART_GRASPER = range(6)
CYL_FIELDS = 22  # R_local_tissue (9), origin (3), r, z0, z1, part side/cap0/cap1, sphere (4)
MARCH_STEP_MM = 1.0
NEWTON_TOL_MM = 1e-3
_EPS_T = 1e-9


@nb.njit(cache=True, inline="always")
def _f(ox, oy, oz, dx, dy, dz, t, coef, x0, y0, inv_g):
    h, hx, hy = spline_eval(coef, x0, y0, inv_g, ox + t * dx, oy + t * dy)
    return oz + t * dz - h, dz - hx * dx - hy * dy


@nb.njit(cache=True)
def _refine_bracket(ox, oy, oz, dx, dy, dz, ta, tb, coef, x0, y0, inv_g):
    """Safeguarded Newton on [ta, tb] with f(ta) > 0 >= f(tb); returns the root."""
    t = 0.5 * (ta + tb)
    for _ in range(80):
        f, df = _f(ox, oy, oz, dx, dy, dz, t, coef, x0, y0, inv_g)
        if f > 0.0:
            ta = t
        else:
            tb = t
        if abs(f) < 1e-10 or tb - ta < 1e-12 * (1.0 + tb):
            return t
        tn = t - f / df if df != 0.0 else 0.5 * (ta + tb)
        if not (ta < tn < tb):
            tn = 0.5 * (ta + tb)
        t = tn
    return t


@nb.njit(cache=True)
def tissue_march(ox, oy, oz, dx, dy, dz, tmin, coef, x0, y0, inv_g, zmax, gmax):
    """First intersection of a ray with the height field (or the z = 0 plane beyond it).

    Marches from where the ray enters the slab ``0 <= z <= zmax`` and refines the first sign
    change of ``f(t) = z(t) - h(x(t), y(t))``. Steps are ``max(f / L, MARCH_STEP_MM)`` with
    ``L = |dz| + gmax * |(dx, dy)|`` a Lipschitz bound of f (``gmax`` bounds the slope of h),
    so far from the surface the march is fast and it never steps over a crossing wider than
    MARCH_STEP_MM. Returns the ray parameter, or -1.0 when the ray misses.
    """
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    lip = abs(dz) + gmax * math.sqrt(dx * dx + dy * dy)
    ta = tmin
    if oz + ta * dz > zmax:
        if dz >= 0.0:
            return -1.0
        ta = (zmax - oz) / dz
    if dz < 0.0:
        tend = -oz / dz + 1e-9  # the z = 0 plane is on or below the surface everywhere
    elif dz > 0.0:
        tend = (zmax - oz) / dz
    else:
        tend = ta + 2000.0 / length
    # Beyond the spline's extent the surface is the z = 0 plane: clip the march to the part of
    # the ray over the extent, and hit the plane analytically elsewhere.
    ny, nx = coef.shape
    g = 1.0 / inv_g
    lo_t, hi_t = ta, tend
    for axis_o, axis_d, bmin, bmax in ((ox, dx, x0 + g, x0 + (nx - 3) * g),
                                       (oy, dy, y0 + g, y0 + (ny - 3) * g)):
        if abs(axis_d) < 1e-15:
            if axis_o < bmin or axis_o > bmax:
                hi_t = lo_t - 1.0
        else:
            t1 = (bmin - axis_o) / axis_d
            t2 = (bmax - axis_o) / axis_d
            lo_t = max(lo_t, min(t1, t2))
            hi_t = min(hi_t, max(t1, t2))
    t_plane = -oz / dz if dz < 0.0 else -1.0
    if hi_t < lo_t:  # never over the phantom
        return t_plane if t_plane >= tmin else -1.0
    if t_plane >= tmin and t_plane < lo_t:
        return t_plane  # reaches the table before the phantom
    ta = lo_t
    tend = hi_t
    fa, _ = _f(ox, oy, oz, dx, dy, dz, ta, coef, x0, y0, inv_g)
    if fa <= 0.0:
        return ta  # the ray starts on or below the surface
    min_step = MARCH_STEP_MM / length
    t = ta
    f = fa
    while t < tend:
        tn = min(t + max(f / lip, min_step), tend)
        fn, _ = _f(ox, oy, oz, dx, dy, dz, tn, coef, x0, y0, inv_g)
        if fn <= 0.0:
            return _refine_bracket(ox, oy, oz, dx, dy, dz, t, tn, coef, x0, y0, inv_g)
        t = tn
        f = fn
    return t_plane if t_plane >= tend else -1.0


@nb.njit(cache=True, inline="always")
def _newton_from(ox, oy, oz, dx, dy, dz, t0, coef, x0, y0, inv_g):
    """Newton from a close initial guess: (t, dh/dx, dh/dy), t = -1.0 if it does not converge.

    Stops once a step is below NEWTON_TOL_MM; Newton converges quadratically, so the error
    left is of the order of the square of that step (well below 1e-6 mm).
    """
    t = t0
    for _ in range(8):
        h, hx, hy = spline_eval(coef, x0, y0, inv_g, ox + t * dx, oy + t * dy)
        df = dz - hx * dx - hy * dy
        if df >= -1e-12:
            return -1.0, 0.0, 0.0  # grazing or back-facing: let the march decide
        dt = (oz + t * dz - h) / df
        t -= dt
        if abs(dt) < NEWTON_TOL_MM:
            return t, hx, hy
    return -1.0, 0.0, 0.0


@nb.njit(cache=True, inline="always")
def cylinder_hit(cyl, k, ox, oy, oz, dx, dy, dz, tmin):
    """Closed-form ray / capped-cylinder intersection; returns (t, part, lx, ly, lz, face)."""
    sx = ox - cyl[k, 18]
    sy = oy - cyl[k, 19]
    sz = oz - cyl[k, 20]
    dd = dx * dx + dy * dy + dz * dz
    proj = (sx * dx + sy * dy + sz * dz) / dd
    px, py, pz = sx - proj * dx, sy - proj * dy, sz - proj * dz
    if px * px + py * py + pz * pz > cyl[k, 21] * cyl[k, 21]:
        return -1.0, 0, 0.0, 0.0, 0.0, 0
    qx, qy, qz = ox - cyl[k, 9], oy - cyl[k, 10], oz - cyl[k, 11]
    lox = cyl[k, 0] * qx + cyl[k, 1] * qy + cyl[k, 2] * qz
    loy = cyl[k, 3] * qx + cyl[k, 4] * qy + cyl[k, 5] * qz
    loz = cyl[k, 6] * qx + cyl[k, 7] * qy + cyl[k, 8] * qz
    ldx = cyl[k, 0] * dx + cyl[k, 1] * dy + cyl[k, 2] * dz
    ldy = cyl[k, 3] * dx + cyl[k, 4] * dy + cyl[k, 5] * dz
    ldz = cyl[k, 6] * dx + cyl[k, 7] * dy + cyl[k, 8] * dz
    r, z0, z1 = cyl[k, 12], cyl[k, 13], cyl[k, 14]
    best = -1.0
    face = 0
    a = ldx * ldx + ldy * ldy
    if a > 1e-18:
        b = 2.0 * (lox * ldx + loy * ldy)
        c = lox * lox + loy * loy - r * r
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            sq = math.sqrt(disc)
            for sgn in (-1.0, 1.0):
                t = (-b + sgn * sq) / (2.0 * a)
                if t > tmin and (best < 0.0 or t < best):
                    z = loz + t * ldz
                    if z0 <= z <= z1:
                        best = t
                        face = 0
    if abs(ldz) > 1e-18:
        for ci in range(2):
            zc = z0 if ci == 0 else z1
            t = (zc - loz) / ldz
            if t > tmin and (best < 0.0 or t < best):
                hx = lox + t * ldx
                hy = loy + t * ldy
                if hx * hx + hy * hy <= r * r:
                    best = t
                    face = 1 + ci
    if best < 0.0:
        return -1.0, 0, 0.0, 0.0, 0.0, 0
    part = int(cyl[k, 15 + face])
    return best, part, lox + best * ldx, loy + best * ldy, loz + best * ldz, face


@nb.njit(cache=True)
def first_hit(ox, oy, oz, dx, dy, dz, tmin, coef, x0, y0, inv_g, zmax, gmax, cyl):
    """First hit of one ray with the whole scene: (t, part), t = -1.0 on a miss."""
    t = tissue_march(ox, oy, oz, dx, dy, dz, tmin, coef, x0, y0, inv_g, zmax, gmax)
    part = PART_TISSUE if t >= 0.0 else PART_NONE
    for k in range(cyl.shape[0]):
        tc, pc, _, _, _, _ = cylinder_hit(cyl, k, ox, oy, oz, dx, dy, dz, tmin)
        if tc >= 0.0 and (t < 0.0 or tc < t):
            t = tc
            part = pc
    return t, part


@nb.njit(parallel=True, cache=True, fastmath=_FASTMATH)
def geometry_pass(rays, R_tc, O, coef, x0, y0, inv_g, zmax, gmax, cyl, cyl_box, coarse,
                  tex, tex_h, tex_w, tex_lut, tex_x0, tex_y0, tex_inv_s, marker, z_near, z_far,
                  wrap, faces, face_s, face_ks, materials, light, shade,
                  out_t, out_part, out_albedo, out_normal, out_spec, out_local, out_rad):
    """Ray-cast every pixel; fill the G-buffer and the radiance under a point light.

    out_t: depth (camera z, mm; 0 where nothing), out_part: part id, out_albedo: linear RGB,
    out_normal: unit normal in the tissue frame, out_spec: (ks, shininess), out_local: hit point
    in the part's frame (the probe frame for the probe; NaN for tissue), out_rad: Lambert +
    Blinn-Phong radiance from the point light at ``light`` (tissue frame) with inverse-square
    fall-off, or the albedo when ``shade`` is False. ``tex`` is the tissue texture
    (``tex_h`` x ``tex_w`` texels, uint8 sRGB-coded RGB and wetness * 255) in 8 x 8 tiles, shape
    (tiles_y, tiles_x, 8, 8, 4), so that bilinear neighbours share cache lines; it is decoded
    through ``tex_lut`` (256 linear values) before filtering. ``cyl_box`` holds, per cylinder, the
    bounding rectangle ``(x_min, x_max, y_min, y_max)`` of its projection in ideal normalised
    image coordinates (a ray outside it cannot hit the cylinder). ``faces`` (2, S, S, 3) holds the
    front and back face textures of the marked probe body (``face_s`` texels per mm, 0 for none;
    mapping as :meth:`radioguide.marker.design.MarkerDesign.face_texture`), shown with specular
    weight ``face_ks``. ``wrap`` (3, 4) maps probe-frame points to the frame of the printed
    strip (``T_marker_probe``: the identity for a strip wrapped exactly), where the strip's
    texture is looked up.
    """
    H, W = rays.shape[0], rays.shape[1]
    ch = (H - 1) // coarse + 2
    cw = (W - 1) // coarse + 2
    ct = np.empty((ch, cw))
    ox, oy, oz = O[0], O[1], O[2]
    for cj in nb.prange(ch):
        v = min(cj * coarse, H - 1)
        for ci in range(cw):
            u = min(ci * coarse, W - 1)
            rx, ry, rz = rays[v, u, 0], rays[v, u, 1], rays[v, u, 2]
            dx = R_tc[0, 0] * rx + R_tc[0, 1] * ry + R_tc[0, 2] * rz
            dy = R_tc[1, 0] * rx + R_tc[1, 1] * ry + R_tc[1, 2] * rz
            dz = R_tc[2, 0] * rx + R_tc[2, 1] * ry + R_tc[2, 2] * rz
            ct[cj, ci] = tissue_march(ox, oy, oz, dx, dy, dz, _EPS_T, coef, x0, y0, inv_g, zmax,
                                      gmax)
    tw_m = marker.shape[1]
    th_m = marker.shape[0]
    for v in nb.prange(H):
        cj = v // coarse
        fv = (v - cj * coarse) / coarse
        v1 = min((cj + 1) * coarse, H - 1)
        if v1 > cj * coarse:
            fv = (v - cj * coarse) / (v1 - cj * coarse)
        t_prev1 = -1.0  # tissue depths of the two previous pixels of this row (Newton starts)
        t_prev2 = -1.0
        for u in range(W):
            ci = u // coarse
            u1 = min((ci + 1) * coarse, W - 1)
            fu = 0.0
            if u1 > ci * coarse:
                fu = (u - ci * coarse) / (u1 - ci * coarse)
            rx, ry, rz = rays[v, u, 0], rays[v, u, 1], rays[v, u, 2]
            dx = R_tc[0, 0] * rx + R_tc[0, 1] * ry + R_tc[0, 2] * rz
            dy = R_tc[1, 0] * rx + R_tc[1, 1] * ry + R_tc[1, 2] * rz
            dz = R_tc[2, 0] * rx + R_tc[2, 1] * ry + R_tc[2, 2] * rz
            a00, a01 = ct[cj, ci], ct[cj, ci + 1]
            a10, a11 = ct[cj + 1, ci], ct[cj + 1, ci + 1]
            lo = min(min(a00, a01), min(a10, a11))
            hi = max(max(a00, a01), max(a10, a11))
            t = -1.0
            gx = gy = 0.0
            if lo > 0.0 and hi - lo < 0.02 * lo + 1.0:
                t0 = ((1 - fu) * (1 - fv) * a00 + fu * (1 - fv) * a01
                      + (1 - fu) * fv * a10 + fu * fv * a11)
                start = t0
                if t_prev1 > 0.0 and t_prev2 > 0.0:
                    guess = 2.0 * t_prev1 - t_prev2  # linear extrapolation along the row
                    if abs(guess - t0) < 0.01 * t0 + 0.5:
                        start = guess
                t, gx, gy = _newton_from(ox, oy, oz, dx, dy, dz, start, coef, x0, y0, inv_g)
                if t > 0.0 and abs(t - t0) > 0.05 * t0 + 2.0:
                    t = -1.0
            if t <= 0.0:
                t = tissue_march(ox, oy, oz, dx, dy, dz, _EPS_T, coef, x0, y0, inv_g, zmax, gmax)
                if t > 0.0:
                    _, gx, gy = spline_eval(coef, x0, y0, inv_g, ox + t * dx, oy + t * dy)
            t_prev2 = t_prev1
            t_prev1 = t
            part = PART_TISSUE if t > 0.0 else PART_NONE
            lx = ly = lz = math.nan
            cface = 0
            ck = -1
            for k in range(cyl.shape[0]):
                if (rx < cyl_box[k, 0] or rx > cyl_box[k, 1] or ry < cyl_box[k, 2]
                        or ry > cyl_box[k, 3]):
                    continue
                tc, pc, hx_, hy_, hz_, fc = cylinder_hit(cyl, k, ox, oy, oz, dx, dy, dz, _EPS_T)
                if tc > 0.0 and (t <= 0.0 or tc < t):
                    t = tc
                    part = pc
                    lx, ly, lz = hx_, hy_, hz_
                    cface = fc
                    ck = k
            if part == PART_NONE:
                out_t[v, u] = 0.0
                out_part[v, u] = 0
                for c in range(3):
                    out_albedo[v, u, c] = 0.0
                    out_normal[v, u, c] = 0.0
                    out_local[v, u, c] = math.nan
                out_spec[v, u, 0] = 0.0
                out_spec[v, u, 1] = 1.0
                for c in range(3):
                    out_rad[v, u, c] = 0.0
                continue
            out_t[v, u] = t
            out_part[v, u] = part
            px, py = ox + t * dx, oy + t * dy
            ks = materials[part, 3]
            mode = int(materials[part, 5])
            ar, ag, ab = materials[part, 0], materials[part, 1], materials[part, 2]
            if part == PART_TISSUE:
                n = math.sqrt(gx * gx + gy * gy + 1.0)
                nx_, ny_, nz_ = -gx / n, -gy / n, 1.0 / n
                iu, iv, iu1, iv1, au, av = tex_bilinear(
                    tex_h, tex_w, (px - tex_x0) * tex_inv_s, (py - tex_y0) * tex_inv_s, True)
                w00 = (1 - au) * (1 - av)
                w01 = au * (1 - av)
                w10 = (1 - au) * av
                w11 = au * av
                t00 = tex[iv >> 3, iu >> 3, iv & 7, iu & 7]
                t01 = tex[iv >> 3, iu1 >> 3, iv & 7, iu1 & 7]
                t10 = tex[iv1 >> 3, iu >> 3, iv1 & 7, iu & 7]
                t11 = tex[iv1 >> 3, iu1 >> 3, iv1 & 7, iu1 & 7]
                ar = (w00 * tex_lut[t00[0]] + w01 * tex_lut[t01[0]] + w10 * tex_lut[t10[0]]
                      + w11 * tex_lut[t11[0]])
                ag = (w00 * tex_lut[t00[1]] + w01 * tex_lut[t01[1]] + w10 * tex_lut[t10[1]]
                      + w11 * tex_lut[t11[1]])
                ab = (w00 * tex_lut[t00[2]] + w01 * tex_lut[t01[2]] + w10 * tex_lut[t10[2]]
                      + w11 * tex_lut[t11[2]])
                ks = ks * (w00 * t00[3] + w01 * t01[3] + w10 * t10[3] + w11 * t11[3]) * (
                    1.0 / 255.0)
                for c in range(3):
                    out_local[v, u, c] = math.nan
            else:
                if cface == 0:
                    nlx, nly, nlz = lx / cyl[ck, 12], ly / cyl[ck, 12], 0.0
                else:
                    nlx, nly, nlz = 0.0, 0.0, (-1.0 if cface == 1 else 1.0)
                # local -> tissue: R_tissue_local = transpose of the stored rows
                nx_ = cyl[ck, 0] * nlx + cyl[ck, 3] * nly + cyl[ck, 6] * nlz
                ny_ = cyl[ck, 1] * nlx + cyl[ck, 4] * nly + cyl[ck, 7] * nlz
                nz_ = cyl[ck, 2] * nlx + cyl[ck, 5] * nly + cyl[ck, 8] * nlz
                out_local[v, u, 0] = lx
                out_local[v, u, 1] = ly
                out_local[v, u, 2] = lz
                if mode == 2 and cface == 0 and th_m > 0:
                    mx = wrap[0, 0] * lx + wrap[0, 1] * ly + wrap[0, 2] * lz + wrap[0, 3]
                    my = wrap[1, 0] * lx + wrap[1, 1] * ly + wrap[1, 2] * lz + wrap[1, 3]
                    mz = wrap[2, 0] * lx + wrap[2, 1] * ly + wrap[2, 2] * lz + wrap[2, 3]
                    theta = math.atan2(my, mx)
                    if theta < 0.0:
                        theta += 2.0 * math.pi
                    mv = th_m * (-mz - z_near) / (z_far - z_near)
                    if 0.0 <= mv <= th_m:
                        mu = tw_m * theta / (2.0 * math.pi) - 0.5
                        mu = mu - tw_m * math.floor(mu / tw_m)
                        iu = int(mu)
                        au = mu - iu
                        iu1 = (iu + 1) % tw_m
                        iu = iu % tw_m
                        fvv = min(max(mv - 0.5, 0.0), th_m - 1.0)
                        iv = min(int(fvv), max(th_m - 2, 0))
                        av = fvv - iv
                        iv1 = min(iv + 1, th_m - 1)
                        ar = bilerp(marker, iv, iu, iv1, iu1, au, av, 0)
                        ag = bilerp(marker, iv, iu, iv1, iu1, au, av, 1)
                        ab = bilerp(marker, iv, iu, iv1, iu1, au, av, 2)
                face_tex = -1
                if face_s > 0.0 and cface == 2 and part == PART_PROBE_FACE:
                    face_tex = 0
                elif face_s > 0.0 and cface == 1 and mode == 2:
                    face_tex = 1
                if face_tex >= 0:
                    half = 0.5 * faces.shape[1] / face_s
                    fu_ = min(max((lx + half) * face_s - 0.5, 0.0), faces.shape[2] - 1.001)
                    fy = half - ly if face_tex == 0 else ly + half
                    fv_ = min(max(fy * face_s - 0.5, 0.0), faces.shape[1] - 1.001)
                    iu, iv = int(fu_), int(fv_)
                    au, av = fu_ - iu, fv_ - iv
                    ft = faces[face_tex]
                    ar = bilerp(ft, iv, iu, iv + 1, iu + 1, au, av, 0)
                    ag = bilerp(ft, iv, iu, iv + 1, iu + 1, au, av, 1)
                    ab = bilerp(ft, iv, iu, iv + 1, iu + 1, au, av, 2)
                    ks = face_ks
            out_albedo[v, u, 0] = ar
            out_albedo[v, u, 1] = ag
            out_albedo[v, u, 2] = ab
            out_normal[v, u, 0] = nx_
            out_normal[v, u, 1] = ny_
            out_normal[v, u, 2] = nz_
            out_spec[v, u, 0] = ks
            out_spec[v, u, 1] = materials[part, 4]
            if not shade:
                out_rad[v, u, 0] = ar
                out_rad[v, u, 1] = ag
                out_rad[v, u, 2] = ab
                continue
            pz = oz + t * dz
            r0, r1, r2 = point_light(px, py, pz, nx_, ny_, nz_, ox, oy, oz, light, ar, ag, ab,
                                      ks, materials[part, 4])
            out_rad[v, u, 0] = r0
            out_rad[v, u, 1] = r1
            out_rad[v, u, 2] = r2
