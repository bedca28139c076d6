"""Pose the probe from an end face's ring of dots, where the lines are seen nearly end-on.

Nearly end-on the marker's lines foreshorten until their features merge, while an end face is
seen almost squarely. Each face carries a ring of equal dots (the front face a centre dot too,
which tells the faces apart; the back face's centre is the cable). The ring's dots are found as
an ellipse through five or more detected dots; in the ellipse's normalised frame (the affine map
taking it to the unit circle) their angles are the ring's angles up to a rotation and a
reflection, which numbers them. The ring is planar: ``cv2.SOLVEPNP_IPPE`` (Collins and Bartoli,
IJCV 2014) gives two poses mirrored about the line of sight, told apart by what each predicts
beside the front face: the probe's body (dark casing, marker white, green stripe), not tissue;
over the back face: the tether cable where it hides the face, and the body beside the face
where the two poses' axes are far apart. The ring is symmetric, so the
roll is left free (it does not move the tip, the axis or the sensing area).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.marker.design import MarkerDesign
from radioguide.tracking.pose import PoseEstimate

__all__ = ["FaceRing", "estimate_face_pose", "face_rings", "probe_likeness"]

# a ring candidate: its dots, a centre dot if any, and each ring dot's slot (indices into the
# detected dots)
FaceRing = tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]

_RING_TOL = 0.12  # |normalised radius - 1| of a ring dot
_SLOT_TOL = 0.3  # angle residual of a ring dot, in slots
_MAX_ERR_PX = 1.5  # RMS reprojection error of an accepted face pose
_MARGIN = 0.25  # evidence (body or cable) one mirrored pose needs over the other
_SAME_AXIS_RAD = math.radians(1.5)  # mirrored poses this close need no evidence
_BODY_APART_RAD = math.radians(30.0)  # back-face poses this far apart: the body beside tells


def probe_likeness(hsv: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Which pixels do not look like tissue (saturated red to yellow, not dark).

    Args:
        hsv: (..., 3) uint8 OpenCV HSV (hue 0-180).

    Returns:
        Boolean array of the leading shape: the probe's casing (dark), the marker (white,
        black) and its green stripe are True.
    """
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    tissue = ((h <= 25) | (h >= 155)) & (s >= 60) & (v >= 60)
    return ~tissue


def _pixels(rgb: NDArray[np.uint8], ij: NDArray[np.intp], code: int) -> NDArray[np.uint8]:
    """The image's pixels at ``ij`` ((K, 2) x, y), colour-converted with ``code``."""
    return cv2.cvtColor(np.ascontiguousarray(rgb[ij[:, 1], ij[:, 0]][:, None]), code)[:, 0]


def _normalised(ellipse: tuple, pts: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """Radius and angle of points in the frame that maps ``ellipse`` to the unit circle."""
    (cx, cy), (w, h), ang = ellipse
    a = math.radians(ang)
    d = pts - [cx, cy]
    u = (d[:, 0] * math.cos(a) + d[:, 1] * math.sin(a)) / max(w / 2, 1e-9)
    v = (-d[:, 0] * math.sin(a) + d[:, 1] * math.cos(a)) / max(h / 2, 1e-9)
    return np.hypot(u, v), np.arctan2(v, u)


def _ring_residual(pts: NDArray[np.float64]) -> float:
    """Largest |normalised radius - 1| of points about the ellipse fitted through them."""
    r, _ = _normalised(cv2.fitEllipse(pts.astype(np.float32)), pts)
    return float(np.abs(r - 1.0).max())


def face_rings(dots: NDArray[np.float64], sizes: NDArray[np.float64], design: MarkerDesign
               ) -> list[FaceRing]:
    """Candidate face rings among detected dots, largest first.

    Args:
        dots: (N, 2) detected dot centres, px.
        sizes: (N,) their diameters, px.
        design: The marker (without ``face_code`` there is none).

    Returns:
        ``(ring dot indices, centre dot indices, their slots)`` per candidate.
    """
    if not design.face_code or len(dots) < 5:
        return []
    ratio = 2 * design.face_ring_mm / design.face_dot_mm  # ring diameter in dot diameters
    found: dict[tuple[int, ...], tuple[NDArray, NDArray, NDArray]] = {}
    taken = np.zeros(len(dots), bool)
    for i in range(len(dots)):
        if taken[i]:  # already on a ring: it would find the same one
            continue
        near = np.linalg.norm(dots - dots[i], axis=1) <= 1.3 * ratio * sizes[i]
        near &= (sizes < 1.8 * sizes[i]) & (sizes > sizes[i] / 1.8)
        members = np.flatnonzero(near)
        if len(members) > design.face_dots + 5:  # a ring, its centre and four strays at most
            continue
        fits = False
        for _ in range(5):  # drop the dot whose removal fits the rest best, while any is off
            if len(members) < 5:
                break
            if _ring_residual(dots[members]) < _RING_TOL:
                fits = True
                break
            if len(members) == 5:
                break
            drop = min(range(len(members)),
                       key=lambda k: _ring_residual(dots[np.delete(members, k)]))
            members = np.delete(members, drop)
        if not fits or len(members) > design.face_dots:
            continue
        members = np.sort(members)
        ellipse = cv2.fitEllipse(dots[members].astype(np.float32))
        slots = _slots(_normalised(ellipse, dots[members])[1], design.face_dots)
        if min(ellipse[1]) < 4.0 or slots is None:
            continue
        r_all, _ = _normalised(ellipse, dots)
        centre = np.flatnonzero((r_all < 0.25) & (sizes < 1.8 * np.median(sizes[members])))
        found[tuple(members.tolist())] = (members, centre, slots)
        taken[members] = True
    return sorted(found.values(), key=lambda c: -len(c[0]))


def _slots(angles: NDArray[np.float64], n: int) -> NDArray[np.intp] | None:
    """Ring slot of each angle (the first at slot 0), or None if they do not sit on slots."""
    step = 2 * math.pi / n
    rel = np.mod(angles - angles[0], 2 * math.pi) / step
    slots = np.round(rel).astype(int) % n
    if np.any(np.abs(rel - np.round(rel)) > _SLOT_TOL) or len(set(slots.tolist())) < len(slots):
        return None
    return slots


def _side_samples(design: MarkerDesign, face: str) -> NDArray[np.float64]:
    """(N, 3) points on the body's side next to a face, in frame P."""
    z0 = 0.0 if face == "front" else -design.body_length_mm
    sign = -1.0 if face == "front" else 1.0
    phis = np.linspace(0.0, 2 * math.pi, 48, endpoint=False)
    zs = z0 + sign * np.linspace(1.0, 20.0, 12)
    r = design.radius_mm
    return np.array([[r * math.cos(p), r * math.sin(p), z] for z in zs for p in phis])


def _body_evidence(cam: PinholeCamera, design: MarkerDesign, face: str, rvec: NDArray,
                   tvec: NDArray, rgb: NDArray[np.uint8]) -> float:
    """Fraction of the body's predicted visible side (next to the face) that looks like probe.

    Only side points facing the camera and outside the face's image (the face is nearer and
    hides what lies behind it) count; NaN when none is predicted.
    """
    pts = _side_samples(design, face)
    R, _ = cv2.Rodrigues(rvec)
    cam_pts = pts @ R.T + tvec
    normal = (pts * [1.0, 1.0, 0.0]) @ R.T / design.radius_mm  # unit, outward
    facing = np.einsum("ij,ij->i", normal, -cam_pts) > 0.02 * np.linalg.norm(cam_pts, axis=1)
    proj, _ = cv2.projectPoints(pts, rvec, tvec, cam.K, cam.dist)
    uv = proj.reshape(-1, 2)
    rim = design.radius_mm * np.column_stack([np.cos(np.linspace(0, 2 * math.pi, 64)),
                                              np.sin(np.linspace(0, 2 * math.pi, 64)),
                                              np.zeros(64)])
    rim[:, 2] = 0.0 if face == "front" else -design.body_length_mm
    rim_uv, _ = cv2.projectPoints(rim, rvec, tvec, cam.K, cam.dist)
    hull = rim_uv.reshape(-1, 1, 2).astype(np.float32)
    outside = np.array([cv2.pointPolygonTest(hull, (float(u), float(v)), True) < -1.5
                        for u, v in uv])
    h, w = rgb.shape[:2]
    ij = np.round(uv).astype(int)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    use = facing & outside & inside
    if not np.any(use):
        return math.nan
    return float(probe_likeness(_pixels(rgb, ij[use], cv2.COLOR_RGB2HSV)).mean())


def _cable_evidence(cam: PinholeCamera, design: MarkerDesign, rvec: NDArray, tvec: NDArray,
                    rgb: NDArray[np.uint8]) -> float:
    """How well the cable a pose predicts over the back face matches the image, in [-1, 1].

    The tether leaves the back face's centre along the axis, towards a camera that sees that
    face: which face points it hides depends on the tilt, and the two mirrored poses put it on
    opposite sides. Face points away from the ring dots are sampled; the score is the relative
    brightness of those the pose leaves visible over those it says the cable hides.
    """
    R, _ = cv2.Rodrigues(rvec)
    eye = -R.T @ tvec  # camera centre in frame P
    rr, pp = np.meshgrid(np.linspace(0.1, 0.92, 14) * design.radius_mm,
                         np.linspace(0.0, 2 * math.pi, 36, endpoint=False))
    q = np.column_stack([(rr * np.cos(pp)).ravel(), (rr * np.sin(pp)).ravel(),
                         np.full(rr.size, -design.body_length_mm)])
    ring = design.points("back_dot")
    q = q[np.linalg.norm(q[:, None, :2] - ring[None, :, :2], axis=2).min(1)
          > 0.9 * design.face_dot_mm]
    # nearest approach of each sight line (eye -> q) to the cable's axis (x = y = 0)
    dxy = q[:, :2] - eye[:2]
    u = np.clip(-(dxy @ eye[:2]) / np.maximum(np.sum(dxy**2, axis=1), 1e-12), 0.0, 1.0)
    hidden = np.linalg.norm(eye[:2] + u[:, None] * dxy, axis=1) < design.cable_radius_mm
    proj, _ = cv2.projectPoints(q, rvec, tvec, cam.K, cam.dist)
    ij = np.round(proj.reshape(-1, 2)).astype(int)
    h, w = rgb.shape[:2]
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    if not (np.any(ok & hidden) and np.any(ok & ~hidden)):
        return math.nan
    g = _pixels(rgb, ij[ok], cv2.COLOR_RGB2GRAY).astype(np.float64)
    seen, covered = g[~hidden[ok]].mean(), g[hidden[ok]].mean()
    return float((seen - covered) / max(seen, covered, 1.0))


def _back_evidence(cam: PinholeCamera, design: MarkerDesign, rvec: NDArray, tvec: NDArray,
                   rgb: NDArray[np.uint8], with_body: bool) -> float:
    """Evidence for a pose on the back face: the cable over it, and the body beside it.

    The cable (:func:`_cable_evidence`, -1 where it predicts nothing) alone told the mirrored
    poses apart by 0.24 on two far defocused views (a blurred cable is paler). Where the two
    poses' axes are far apart (``with_body``), the body beside the face
    (:func:`_body_evidence`, 0.5 where none is predicted) is added: probe for the right pose
    (0.85-1.0 on 175 views of seven factors), mostly tissue for its mirror, which turns the body
    aside (0.04-0.61 on 173 of them, 0.99-1.0 on two that the cable told apart; 74 and 90
    degrees off on the two defocused views). Near end-on the mirror tilts the axis by ~12
    degrees only, its body still falls on the probe's casing and cable, and it scored higher
    than the right pose (0.93 against 0.80).
    """
    cable = _cable_evidence(cam, design, rvec, tvec, rgb)
    score = -1.0 if math.isnan(cable) else cable
    if with_body:
        body = _body_evidence(cam, design, "back", rvec, tvec, rgb)
        score += 0.5 if math.isnan(body) else body
    return score


def _axis_angle(rv_a: NDArray, rv_b: NDArray) -> float:
    za = cv2.Rodrigues(rv_a)[0][:, 2]
    zb = cv2.Rodrigues(rv_b)[0][:, 2]
    return math.acos(float(np.clip(za @ zb, -1.0, 1.0)))


def _face_poses(cam: PinholeCamera, design: MarkerDesign, face: str, img: NDArray[np.float64],
                slots: NDArray[np.intp], centre_img: NDArray[np.float64] | None
                ) -> list[tuple[NDArray, NDArray, float, NDArray, NDArray]]:
    """IPPE poses of a numbered ring (both ring directions): (rvec, tvec, err, obj, img)."""
    model = design.points(f"{face}_dot")
    out = []
    for direction in (1, -1):
        obj = model[(direction * slots) % design.face_dots]
        im = img
        if centre_img is not None:
            obj = np.vstack([obj, model[design.face_dots]])
            im = np.vstack([img, centre_img])
        # IPPE on the face's own plane z = 0 (OpenCV's returned error was NaN at times for a
        # plane at z = -35 mm), moved back to frame P
        shift = np.array([0.0, 0.0, obj[0, 2]])
        n, rvs, tvs, _ = cv2.solvePnPGeneric(obj - shift, im, cam.K, cam.dist,
                                             flags=cv2.SOLVEPNP_IPPE)
        for k in range(n):
            rv = rvs[k].reshape(3)
            R, _ = cv2.Rodrigues(rv)
            tv = tvs[k].reshape(3) - R @ shift
            normal = R[:, 2] if face == "front" else -R[:, 2]
            centre = R @ obj.mean(0) + tv
            proj, _ = cv2.projectPoints(obj, rv, tv, cam.K, cam.dist)
            err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - im) ** 2, axis=1))))
            if tv[2] > 0 and normal @ centre < 0 and np.isfinite(err) and err <= _MAX_ERR_PX:
                out.append((rv, tv, err, obj, im))
    return out


def estimate_face_pose(cam: PinholeCamera, design: MarkerDesign, dots: NDArray[np.float64],
                       rings: list[FaceRing], rgb: NDArray[np.uint8]) -> PoseEstimate | None:
    """Pose the probe from a face ring among the detected dots.

    Args:
        cam: The camera.
        design: The marker (without ``face_code`` there is nothing to find).
        dots: (N, 2) detected dot centres, px.
        rings: Their face rings (:func:`face_rings`); the first three are tried.
        rgb: (H, W, 3) uint8 RGB image the dots were found in.

    Returns:
        The pose, or None. Its ``stripe`` holds the evidence's margin between the two mirrored
        poses (1 when they agree; 0.25 when neither predicts anything visible beside the face).
    """
    for ring, centre, slots in rings[:3]:
        face = "front" if len(centre) == 1 else "back"
        centre_img = dots[centre[0]][None] if face == "front" else None
        poses = _face_poses(cam, design, face, dots[ring], slots, centre_img)
        if not poses:
            continue
        poses.sort(key=lambda p: p[2])
        best = poses[0]
        rivals = [p for p in poses[1:] if _axis_angle(p[0], best[0]) > _SAME_AXIS_RAD]
        margin = 1.0
        if rivals and face == "back":
            apart = _axis_angle(best[0], rivals[0][0]) >= _BODY_APART_RAD
            ev = [_back_evidence(cam, design, p[0], p[1], rgb, apart) for p in (best, rivals[0])]
            margin = abs(ev[0] - ev[1])
            if margin < _MARGIN:
                continue
            if ev[1] > ev[0]:
                best = rivals[0]
        elif rivals:
            ev = [_body_evidence(cam, design, face, p[0], p[1], rgb)
                  for p in (best, rivals[0])]
            if math.isnan(ev[0]) and math.isnan(ev[1]):
                # both see the face squarely (within a degree or two, where perspective alone
                # weakly separates them): the better fit, with the least confidence
                margin = _MARGIN
            else:
                ev = [0.5 if math.isnan(e) else e for e in ev]  # predicts no side: neutral
                margin = abs(ev[0] - ev[1])
                if margin < _MARGIN:
                    continue
                if ev[1] > ev[0]:
                    best = rivals[0]
        rv, tv, err, obj, im = best
        kinds = np.array([f"{face}_dot"] * len(obj))
        return PoseEstimate(np.asarray(rv, float), np.asarray(tv, float), im, obj, kinds, err,
                            margin)
    return None
