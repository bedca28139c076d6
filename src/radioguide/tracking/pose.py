"""Identify marker features and estimate the probe pose (IPPE on two-line units, then all points).

A unit is two neighbouring lines of different kinds: generators of the cylinder, hence coplanar,
so ``cv2.SOLVEPNP_IPPE`` (T. Collins and A. Bartoli, "Infinitesimal plane-based pose
estimation", IJCV 2014) applies. Which rows the visible features are is unknown: every
consistent labelling is posed, IPPE's two solutions are kept only if the features face the
camera and lie in front of it, the relative row shift between the two lines is fixed by the
reprojection error, and the absolute shift (invisible to reprojection: the pattern repeats along
the axis) by the green stripe, whose predicted image must be green. The pose is then refined on
every feature that projects near a detection (``cv2.solvePnPRefineLM``).

Roll about the axis is fixed only up to the marker's symmetry (a turn by two lines looks the
same); it does not move the tip, the axis or the sensing area.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.marker.design import MarkerDesign
from radioguide.tracking.lines import FeatureLine

__all__ = [
    "PoseEstimate",
    "dot_centroid_offsets",
    "estimate_unit_pose",
    "facing_cosines",
    "pose_spread",
    "refine_pose",
    "stripe_box",
    "stripe_score",
]


@dataclass
class PoseEstimate:
    """A pose with its support.

    Attributes:
        rvec: (3,) Rodrigues vector of ``T_cam_probe``.
        tvec: (3,) translation of ``T_cam_probe``, mm.
        image_points: (N, 2) detections used.
        model_points: (N, 3) their marker features in frame P.
        kinds: (N,) ``"dot"``/``"vertex"`` (``"front_dot"``/``"back_dot"`` on a face ring).
        reproj_err_px: RMS reprojection error.
        stripe: Stripe score in [-1, 1] (1: the predicted stripe is green and its neighbours not);
            for a pose from a face ring, the evidence margin over its mirrored pose.
    """

    rvec: NDArray[np.float64]
    tvec: NDArray[np.float64]
    image_points: NDArray[np.float64]
    model_points: NDArray[np.float64]
    kinds: NDArray[np.str_]
    reproj_err_px: float
    stripe: float


def _rms(cam: PinholeCamera, rvec: NDArray, tvec: NDArray, obj: NDArray, img: NDArray) -> float:
    proj, _ = cv2.projectPoints(obj, rvec, tvec, cam.K, cam.dist)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))


def facing_cosines(model: NDArray, rvec: NDArray, tvec: NDArray) -> NDArray[np.float64]:
    """For features on the cylinder, the cosine between the outward normal and the line of sight.

    Args:
        model: (N, 3) feature positions in frame P, mm (on the cylinder).
        rvec: (3,) Rodrigues vector of ``T_cam_probe``.
        tvec: (3,) its translation, mm.

    Returns:
        (N,) cosines: 1 faces the camera squarely, 0 is on the silhouette, < 0 faces away.
    """
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    return _facing(model, R, np.asarray(tvec, dtype=np.float64))


def _facing(model: NDArray, R: NDArray, tvec: NDArray) -> NDArray[np.float64]:
    """:func:`facing_cosines` with the rotation as a (3, 3) matrix."""
    p = model @ R.T + tvec
    normal = (model * [1.0, 1.0, 0.0]) @ R.T
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    return np.einsum("ij,ij->i", normal, -p) / np.maximum(np.linalg.norm(p, axis=1), 1e-12)


_STRIPE_DPHI = np.linspace(-1.0, 1.0, 15)  # stripe samples about the side facing the camera, rad
_STRIPE_STEPS = np.linspace(0.0, 1.0, 3)  # and across each band


def stripe_score(cam: PinholeCamera, design: MarkerDesign, rvec: NDArray, tvec: NDArray,
                 green_mask: NDArray[np.bool_]) -> float:
    """How well the predicted green stripe matches the image's green pixels, in [-1, 1].

    Samples the camera-facing half of the cylinder in three bands (in front of the stripe, on
    it, behind it): the score is the green fraction on the stripe minus that around it.
    """
    R, _ = cv2.Rodrigues(np.asarray(rvec, np.float64))
    return float(_stripe_scores(cam, design, R[None], np.asarray(tvec, np.float64)[None],
                                green_mask)[0])


def stripe_box(cam: PinholeCamera, design: MarkerDesign, rvec: NDArray, tvec: NDArray
               ) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)`` the image box of the green stripe and the bands that score it."""
    ang = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    r = design.radius_mm
    ring = np.array([[r * np.cos(a), r * np.sin(a), -z] for z in
                     (design.z_near_mm - 1.5, design.z_near_mm + design.stripe_mm + 1.0)
                     for a in ang])
    proj, _ = cv2.projectPoints(ring, np.asarray(rvec, np.float64), np.asarray(tvec, np.float64),
                                cam.K, cam.dist)
    pts = proj.reshape(-1, 2)
    x0, y0 = np.floor(pts.min(0)).astype(int) - 3
    x1, y1 = np.ceil(pts.max(0)).astype(int) + 4
    return int(x0), int(y0), int(x1), int(y1)


def _stripe_scores(cam: PinholeCamera, design: MarkerDesign, R: NDArray, tvec: NDArray,
                   green_mask: NDArray[np.bool_]) -> NDArray[np.float64]:
    """:func:`stripe_score` of K poses at once: R (K, 3, 3), tvec (K, 3); returns (K,)."""
    toward_p = -np.einsum("kji,kj->ki", R, tvec) + [0.0, 0.0, design.z_near_mm]
    phis = np.arctan2(toward_p[:, 1], toward_p[:, 0])[:, None] + _STRIPE_DPHI  # (K, A)
    n_k = len(R)
    pts = np.empty((n_k, 3, len(_STRIPE_DPHI), len(_STRIPE_STEPS), 3))  # pose, band, angle, depth
    pts[..., 0] = design.radius_mm * np.cos(phis)[:, None, :, None]
    pts[..., 1] = design.radius_mm * np.sin(phis)[:, None, :, None]
    z_edge, stripe = design.z_near_mm, design.stripe_mm
    bands = np.array([(z_edge - 1.2, z_edge - 0.4),  # before the stripe, on it, behind it
                      (z_edge + 0.25 * stripe, z_edge + 0.75 * stripe),
                      (z_edge + stripe + 0.3, z_edge + stripe + 0.8)])
    pts[..., 2] = -(bands[:, :1] + (bands[:, 1:] - bands[:, :1]) * _STRIPE_STEPS)[None, :, None]
    flat = pts.reshape(n_k, -1, 3)
    uv = cam.project(np.einsum("kij,knj->kni", R, flat) + tvec[:, None])
    uv = np.where(np.isfinite(uv) & (np.abs(uv) < 1e7), uv, -1.0)  # off any image
    uv = np.round(uv).astype(int).reshape(n_k, 3, -1, 2)
    h, w = green_mask.shape
    ok = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
    green = green_mask[np.where(ok, uv[..., 1], 0), np.where(ok, uv[..., 0], 0)] & ok
    frac = green.sum(-1) / np.maximum(ok.sum(-1), 1)  # (K, 3)
    return frac[:, 1] - np.maximum(frac[:, 0], frac[:, 2])


def dot_centroid_offsets(cam: PinholeCamera, design: MarkerDesign, rvec: NDArray,
                         tvec: NDArray, centres: NDArray[np.float64], n_boundary: int = 16
                         ) -> NDArray[np.float64]:
    """Where a dot's image centroid lies relative to the image of its centre, px.

    A blob detector returns the area centroid of the dot's image, which is not the image of the
    dot's centre: perspective and the cylinder's curvature stretch one side of the dot more than
    the other (most near the limb and at short range, where it reaches pixels while a vertex,
    a point, has no such bias). The dot (a circle of the texture, wrapped on the cylinder) is
    projected as a polygon and its area centroid taken (shoelace formula).

    Args:
        cam: The camera.
        design: The marker.
        rvec: (3,) Rodrigues vector of ``T_cam_probe``.
        tvec: (3,) its translation, mm.
        centres: (N, 3) dot centres in frame P, mm (on the cylinder).
        n_boundary: Polygon vertices per dot.

    Returns:
        (N, 2) centroid minus projected centre, px (zero for a dot seen edge-on).
    """
    if len(centres) == 0:
        return np.zeros((0, 2))
    t = np.linspace(0.0, 2.0 * np.pi, n_boundary, endpoint=False)
    rho, r = 0.5 * design.dot_diameter_mm, design.radius_mm
    theta = np.arctan2(centres[:, 1], centres[:, 0])[:, None] + rho * np.cos(t)[None] / r
    z = centres[:, 2:3] + rho * np.sin(t)[None]
    ring = np.stack([r * np.cos(theta), r * np.sin(theta), z], axis=-1).reshape(-1, 3)
    pts = np.vstack([centres, ring])
    proj, _ = cv2.projectPoints(pts, np.asarray(rvec, np.float64), np.asarray(tvec, np.float64),
                                cam.K, cam.dist)
    proj = proj.reshape(-1, 2)
    centre_px, poly = proj[:len(centres)], proj[len(centres):].reshape(len(centres), -1, 2)
    x, y = poly[..., 0], poly[..., 1]
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum(1)
    ok = np.abs(area) > 1e-6
    safe = np.where(ok, area, 1.0)[:, None]
    centroid = np.column_stack([((x + xn) * cross).sum(1), ((y + yn) * cross).sum(1)]) / (
        6.0 * safe)
    return np.where(ok[:, None], centroid - centre_px, 0.0)


def _common_rows(line_a: FeatureLine, line_b: FeatureLine) -> tuple[NDArray, NDArray]:
    """Row numbers of both lines' features in one numbering (smallest 0).

    A line's own gaps say how many rows each step skips only relative to its smallest gap,
    which fails when every other feature is missed. Same-row features of neighbouring lines sit
    side by side, so the line with more gaps is numbered by where its features fall along the
    other (interpolating that line's row spacing, which perspective changes along the axis). The
    relative shift of the two lines is left to the caller.
    """
    def skipped(ln: FeatureLine) -> tuple[int, int]:  # rows its own reading says it misses
        return int(ln.steps.max() - ln.steps.min() + 1 - len(ln.points)), -len(ln.points)

    swap = skipped(line_b) < skipped(line_a)
    ref, other = (line_b, line_a) if swap else (line_a, line_b)
    start, end = ref.points[np.argmin(ref.steps)], ref.points[np.argmax(ref.steps)]
    length = float(np.linalg.norm(end - start))
    if length <= 0 or len(ref.points) < 2:
        return line_a.steps.copy(), line_b.steps - line_b.steps.min()
    direction = (end - start) / length
    order = np.argsort(ref.steps)
    t_ref, s_ref = (ref.points[order] - start) @ direction, ref.steps[order].astype(float)
    t = (other.points - start) @ direction
    rows = np.interp(t, t_ref, s_ref)
    lo, hi = t < t_ref[0], t > t_ref[-1]
    rows[lo] = s_ref[0] - (t_ref[0] - t[lo]) * (s_ref[1] - s_ref[0]) / (t_ref[1] - t_ref[0])
    rows[hi] = s_ref[-1] + (t[hi] - t_ref[-1]) * (s_ref[-1] - s_ref[-2]) / (t_ref[-1] - t_ref[-2])
    # same-row features are side by side only up to a shift along the axis (the chord between
    # the lines is oblique in an oblique view): remove the common fractional part first
    phase = float(np.angle(np.mean(np.exp(2j * np.pi * rows)))) / (2 * np.pi)
    other_rows = np.round(rows - phase).astype(np.intp)
    if np.any(np.diff(other_rows[np.argsort(other.steps)]) <= 0):  # not a clean reading
        other_rows = other.steps - other.steps.min() + other_rows.min()
    ref_rows = ref.steps.astype(np.intp)
    base = min(int(ref_rows.min()), int(other_rows.min()))
    ref_rows, other_rows = ref_rows - base, other_rows - base
    return (other_rows, ref_rows) if swap else (ref_rows, other_rows)


def estimate_unit_pose(cam: PinholeCamera, design: MarkerDesign, line_a: FeatureLine,
                       line_b: FeatureLine, green_mask: NDArray[np.bool_],
                       every_shift: bool = False) -> PoseEstimate | None:
    """Label a unit of two lines and pose it.

    Any two lines of the marker are parallel generators of the cylinder, hence coplanar; the
    thesis's unit is a dot line and its neighbouring vertex line, but two lines of one kind two
    apart serve too (when one pattern is not detected).

    Args:
        cam: The camera.
        design: The marker.
        line_a: A line (its index is fixed to 0 for dots, 1 for vertices: roll is symmetric).
        line_b: Another line, neighbouring ``line_a`` across the axis in the image.
        green_mask: (H, W) green pixels of the image.
        every_shift: Pose every row shift of line b against line a, not only those whose
            homography is nearly a rotation's (:func:`_plausible_shifts`; a feature off its
            place, under glare, can spoil that test for the right shift).

    Returns:
        The best pose, or None when no labelling gives a valid pose.
    """
    n = design.n_lines
    idx_a = 0 if line_a.kind == "dot" else 1
    gap = 1 if line_a.kind != line_b.kind else 2
    candidates: list[PoseEstimate] = []
    rows_a, rows_b = _common_rows(line_a, line_b)
    span = int(max(rows_a.max(), rows_b.max()))
    kinds_ab = np.array([line_a.kind] * len(rows_a) + [line_b.kind] * len(rows_b))
    img_ab = np.vstack([line_a.points, line_b.points]).astype(np.float64)
    th_a = design.line_angle(idx_a)
    n_a = len(rows_a)
    # A labelling gives each feature a row: the unit's first feature sits at row o_a, line b's
    # first at o_b; features whose row falls off the marker are dropped (a line can carry a
    # spurious point at its end); line b may sit rows off (in an oblique view same-row features
    # are not side by side). Labellings with the same o_b - o_a differ by whole rows along the
    # axis, which the repeating pattern does not show: the model points move by a multiple of
    # the row pitch along z, so the pose moves by as much along its axis and each feature's
    # residual stays the same. So each class (axis direction, side of line b, o_b - o_a) is
    # posed once on all its features (IPPE), every o_a is scored from the residuals of the
    # features it keeps, and the labellings that fit best and drop features are posed again on
    # the features they keep.
    scored: list[tuple[NDArray, ...]] = []
    o_a = np.arange(min(0, design.rows - 1 - span) - 2, design.rows - min(span, 2))
    for tip_first in (True, False):
        steps = np.concatenate([rows_a, rows_b] if tip_first else [span - rows_a, span - rows_b])
        for idx_b in ((idx_a + gap) % n, (idx_a - gap) % n):
            th = np.where(np.arange(len(steps)) < n_a, th_a, design.line_angle(idx_b))
            xy = design.radius_mm * np.column_stack([np.cos(th), np.sin(th)])
            shifts = ([int(d) for d in _SHIFTS] if every_shift
                      else _plausible_shifts(cam, design, xy, steps, n_a, img_ab))
            for d in shifts:
                rows0 = steps + np.repeat([0, d], [n_a, len(rows_b)])
                rows = rows0[None] + o_a[:, None]  # (labellings, features)
                on_marker = (rows >= 0) & (rows < design.rows)
                for R, tv, sq_res, valid in _ippe(cam, design, xy, rows0, img_ab):
                    keep = _without_stray(on_marker, sq_res)
                    n_kept = keep.sum(1)
                    ok = (n_kept >= 6) & np.all(valid | ~keep, axis=1)
                    err = np.sqrt((keep * sq_res).sum(1) / np.maximum(n_kept, 1))
                    shifted = tv + (o_a * design.square_mm)[:, None] * R[:, 2]
                    scored += [(n_kept[i], err[i], R, shifted[i], xy, rows[i], keep[i])
                               for i in np.nonzero(ok)[0]]
    if not scored:
        return None
    best = _competing(np.array([lab[0] for lab in scored]), np.array([lab[1] for lab in scored]))
    rotations: list[NDArray] = []
    for i in np.nonzero(best)[0]:
        _, err, R, tv, xy, rows, keep = scored[i]
        poses = [(R, tv, float(err))]
        if not keep.all():  # the class's pose leaned on the features this labelling drops
            poses = [(R_s, tv_s, float(np.sqrt(sq.mean()))) for R_s, tv_s, sq, valid
                     in _ippe(cam, design, xy[keep], rows[keep], img_ab[keep]) if valid.all()]
        obj = np.column_stack([xy[keep], -_depths(design, rows[keep])])
        rotations += [R_s for R_s, _, _ in poses]
        candidates += [PoseEstimate(cv2.Rodrigues(R_s)[0].reshape(3), tv_s, img_ab[keep], obj,
                                    kinds_ab[keep], e, 0.0) for R_s, tv_s, e in poses]
    if not candidates:
        return None
    # the reprojection error fixes the relative row shift of the two lines; among the labellings
    # that fit about equally well (they differ by a shift along the axis, or by the direction
    # of the axis) the green stripe decides
    competing = np.nonzero(_competing(np.array([len(c.image_points) for c in candidates]),
                                      np.array([c.reproj_err_px for c in candidates])))[0]
    stripes = _stripe_scores(cam, design, np.array([rotations[i] for i in competing]),
                             np.array([candidates[i].tvec for i in competing]), green_mask)
    close = [candidates[i] for i in competing]
    for c, stripe in zip(close, stripes, strict=True):
        c.stripe = float(stripe)
    return max(close, key=lambda c: (round(c.stripe, 1), len(c.image_points), -c.reproj_err_px))


_SHIFTS = np.arange(-4, 5)  # row shifts of line b against line a that a labelling may have
_KEPT_SHIFTS = 3  # of them, those with the most metric homography posed (and any as good)


def _plausible_shifts(cam: PinholeCamera, design: MarkerDesign, xy: NDArray, steps: NDArray,
                      n_a: int, img: NDArray) -> list[int]:
    """The row shifts of line b worth posing: those whose homography is nearly a rotation's.

    The unit's features lie in the plane of the two generators: ``u`` across (0 on line a,
    the chord ``c`` on line b), ``v`` along the axis. Shifting line b by ``d`` rows shears
    that plane (``v += d p u / c``), which a homography absorbs exactly, so one homography
    ``H0`` (the unshifted labelling to the undistorted image) gives every shift's,
    ``H_d = H0 S_d^-1``. Only the right shift makes ``[h1 h2]`` of ``H_d`` (in normalised
    camera coordinates) two orthogonal columns of equal length, as a rotation's are (Zhang's
    constraints, "A flexible new technique for camera calibration", IEEE TPAMI 2000). The
    IPPE poses are then solved for the few shifts that come closest, not for all nine.
    """
    chord = float(np.linalg.norm(xy[n_a] - xy[0])) if len(xy) > n_a else 0.0
    if chord < 1e-6 or len(img) < 4:
        return [int(d) for d in _SHIFTS]
    u = np.where(np.arange(len(steps)) < n_a, 0.0, chord)
    model = np.column_stack([u, _depths(design, steps)]).astype(np.float64)
    norm = cv2.undistortPoints(img.reshape(-1, 1, 2).astype(np.float64), cam.K,
                               cam.dist).reshape(-1, 2)
    H0, _ = cv2.findHomography(model, norm, 0)
    if H0 is None or not np.all(np.isfinite(H0)):
        return [int(d) for d in _SHIFTS]
    shear = np.zeros((len(_SHIFTS), 3, 3))
    shear[:] = np.eye(3)
    shear[:, 1, 0] = -_SHIFTS * design.square_mm / chord
    H = H0[None] @ shear
    h1, h2 = H[:, :, 0], H[:, :, 1]
    n1, n2 = np.linalg.norm(h1, axis=1), np.linalg.norm(h2, axis=1)
    cos = np.einsum("ij,ij->i", h1, h2) / np.maximum(n1 * n2, 1e-12)
    ratio = (n1 - n2) / np.maximum(n1 + n2, 1e-12)
    score = np.hypot(cos, ratio)
    order = np.argsort(score)
    keep = set(order[:_KEPT_SHIFTS].tolist()) | set(
        np.nonzero(score <= 1.5 * score[order[0]] + 1e-3)[0].tolist())
    return [int(_SHIFTS[i]) for i in sorted(keep)]


def _without_stray(keep: NDArray[np.bool_], sq_res: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Per labelling, the features it keeps less one that sits far off the others' fit.

    A feature cut by an occluder's edge (the grasper's jaws over the strip, the image border)
    is found pixels from where it is. Kept, it spoils the true labelling's fit, which then loses
    to a labelling that happens to put the stray feature off the marker's end, with the stripe
    in the wrong place (a dot 5 px off at the jaws' edge: one of the 7 of 20 phantom views at
    50-100 mm that the jaws had lost).

    Args:
        keep: (L, N) the features each labelling keeps on the marker.
        sq_res: (N,) squared residuals of the class's pose, px^2.

    Returns:
        (L, N) ``keep`` less, per labelling of at least 7 features, the worst one where its
        residual exceeds 1 px and 3 times the RMS of the rest.
    """
    n = keep.sum(1)
    worst = np.argmax(np.where(keep, sq_res[None], -1.0), axis=1)
    worst_sq = sq_res[worst]
    rest = ((keep * sq_res[None]).sum(1) - worst_sq) / np.maximum(n - 1, 1)
    stray = (n >= 7) & (worst_sq > np.maximum(1.0, 9.0 * rest))
    out = keep.copy()
    out[np.nonzero(stray)[0], worst[stray]] = False
    return out


def _competing(n_points: NDArray[np.intp], errors: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which fits compete: at least 0.8 times the most features, and near the best error.

    Fits that drop many points fit fewer points, hence better: like is compared with like.

    Args:
        n_points: (K,) features each fit rests on.
        errors: (K,) their RMS reprojection errors, px.

    Returns:
        (K,) mask of the fits kept.
    """
    enough = n_points >= 0.8 * n_points.max()
    e_min = errors[enough].min()
    return enough & (errors <= 1.5 * e_min + 0.5)


def _depths(design: MarkerDesign, rows: NDArray[np.intp]) -> NDArray[np.float64]:
    """:meth:`MarkerDesign.row_depth` of each row, mm (any integer row, on or off the marker)."""
    return design.row_depth(0) + rows * design.square_mm


def _ippe(cam: PinholeCamera, design: MarkerDesign, xy: NDArray, rows: NDArray[np.intp],
          img: NDArray) -> list[tuple[NDArray, NDArray, NDArray, NDArray]]:
    """IPPE's solutions for one labelling of coplanar features.

    Args:
        cam: The camera.
        design: The marker.
        xy: (N, 2) the features' x, y in frame P, mm.
        rows: (N,) their rows.
        img: (N, 2) their detections, px.

    Returns:
        Per solution ``(R, tvec, squared residual (N,) px^2, valid (N,))``: valid where the
        feature lies in front of the camera with its outward normal towards it.
    """
    obj = np.column_stack([xy, -_depths(design, rows)])
    k, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, cam.K, cam.dist, flags=cv2.SOLVEPNP_IPPE)
    out = []
    for rv, tv in zip(rvecs[:k], tvecs[:k], strict=True):
        rv, tv = rv.reshape(3), tv.reshape(3)
        if not (np.all(np.isfinite(rv)) and np.all(np.isfinite(tv))):
            continue
        R, _ = cv2.Rodrigues(rv)
        valid = ((obj @ R.T + tv)[:, 2] > 0) & (_facing(obj, R, tv) > 0)
        proj, _ = cv2.projectPoints(obj, rv, tv, cam.K, cam.dist)
        out.append((R, tv, np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1), valid))
    return out


def refine_pose(cam: PinholeCamera, design: MarkerDesign, est: PoseEstimate,
                dots: NDArray[np.float64], vertices: NDArray[np.float64],
                gate_px: float | None = None) -> PoseEstimate:
    """Add every feature that projects near a detection of its kind, and refine (LM).

    Args:
        cam: The camera.
        design: The marker.
        est: Initial pose.
        dots: (N, 2) detected dots.
        vertices: (M, 2) detected vertices.
        gate_px: Matching radius (default: 0.35 x the projected pitch).

    Returns:
        The refined pose (the input if refinement does not improve it).
    """
    rvec, tvec = est.rvec.copy(), est.tvec.copy()
    current = est
    for _ in range(2):
        obj, img, kinds = [], [], []
        R, _ = cv2.Rodrigues(rvec)
        for kind, det in (("dot", dots), ("vertex", vertices)):
            if len(det) == 0:
                continue
            model = design.points(kind)
            p_cam = model @ R.T + tvec
            facing = facing_cosines(model, rvec, tvec)
            proj, _ = cv2.projectPoints(model, rvec, tvec, cam.K, cam.dist)
            proj = proj.reshape(-1, 2)
            f = cam.K[0, 0]
            pitch_px = f * design.square_mm / np.maximum(p_cam[:, 2], 1e-6)
            gate = 0.35 * pitch_px if gate_px is None else np.full(len(model), gate_px)
            dist = np.linalg.norm(proj[:, None] - det[None], axis=2)
            j = dist.argmin(1)
            ok = (dist[np.arange(len(model)), j] < gate) & (facing > 0.15)
            for i in np.nonzero(ok)[0]:
                obj.append(model[i])
                img.append(det[j[i]])
                kinds.append(kind)
        if len(obj) < 4:
            break
        obj_a, img_a, kinds_a = np.array(obj), np.array(img), np.array(kinds)
        # a dot's detection is its image centroid: move it to the image of its centre
        dot = kinds_a == "dot"
        img_a[dot] -= dot_centroid_offsets(cam, design, rvec, tvec, obj_a[dot])
        rv, tv = cv2.solvePnPRefineLM(obj_a, img_a, cam.K, cam.dist, rvec.copy(), tvec.copy())
        # drop matches that do not fit (biased blobs at the limb, wrong neighbours), refit once
        proj, _ = cv2.projectPoints(obj_a, rv, tv, cam.K, cam.dist)
        res = np.linalg.norm(proj.reshape(-1, 2) - img_a, axis=1)
        inl = res <= max(3.0 * float(np.median(res)), 1.0)
        if inl.sum() >= 4 and not inl.all():
            obj_a, img_a, kinds_a = obj_a[inl], img_a[inl], kinds_a[inl]
            rv, tv = cv2.solvePnPRefineLM(obj_a, img_a, cam.K, cam.dist, rv, tv)
        rv, tv = rv.reshape(3), tv.reshape(3)
        err = _rms(cam, rv, tv, obj_a, img_a)
        if not np.all(np.isfinite(tv)) or tv[2] <= 0 or err > max(2.0 * current.reproj_err_px, 1.5):
            break
        rvec, tvec = rv, tv
        current = PoseEstimate(rv, tv, img_a, obj_a, kinds_a, err, est.stripe)
    return current


def pose_spread(cam: PinholeCamera, est: PoseEstimate, sigma_px: float | None = None
                ) -> tuple[float, float]:
    """How well the features fix the probe's axis and tip: first-order standard deviations.

    The covariance of ``(rvec, tvec)`` is ``sigma^2 (J^T J)^-1`` with ``J`` the Jacobian of the
    projected features (``cv2.projectPoints``); it is carried to the axis (``R e_z``, by finite
    differences of the Rodrigues map) and the tip (the origin of frame P, i.e. ``tvec``).
    Features on two neighbouring lines only are nearly coplanar and leave the tilt of the axis
    weakly fixed; a third line helps, a second camera more.

    Args:
        cam: The camera.
        est: A pose with its identified features (at least 4).
        sigma_px: Image noise per coordinate, px (default: the pose's RMS error, at least
            0.2 px).

    Returns:
        ``(axis_deg, tip_mm)``: the standard deviation of the axis direction (deg) and of the tip
        position (mm, root of the trace); infinite when the features do not fix the pose.
    """
    if len(est.model_points) < 4:
        return math.inf, math.inf
    sigma = max(est.reproj_err_px, 0.2) if sigma_px is None else sigma_px
    _, jac = cv2.projectPoints(est.model_points, est.rvec, est.tvec, cam.K, cam.dist)
    J = jac[:, :6]
    try:
        cov = sigma ** 2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return math.inf, math.inf
    eps = 1e-6
    R0, _ = cv2.Rodrigues(est.rvec)
    dA = np.empty((3, 3))
    for i in range(3):
        step = np.zeros(3)
        step[i] = eps
        Ri, _ = cv2.Rodrigues(est.rvec + step)
        dA[:, i] = (Ri[:, 2] - R0[:, 2]) / eps
    cov_axis = dA @ cov[:3, :3] @ dA.T
    axis_std = math.degrees(math.sqrt(max(float(np.trace(cov_axis)), 0.0)))
    tip_std = math.sqrt(max(float(np.trace(cov[3:, 3:])), 0.0))
    return axis_std, tip_std
