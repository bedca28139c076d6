"""The row shift along the axis from the probe's front end, where the green stripe is hidden.

The marker's pattern repeats along the axis: labellings of the features that differ by whole rows
fit equally well, and the green stripe next to the tip-side edge tells them apart
(:func:`radioguide.tracking.pose.stripe_score`). Under a grasper's jaws or blood the stripe
may be hidden while the probe's front end, a row or two beyond it, still stands against the
tissue. Each shifted pose predicts that end elsewhere: the right one has probe just inside its
front end and tissue just beyond, a pose shifted a row towards the tip has tissue inside, one
shifted away has the probe's cap beyond. Probe and tissue are told apart by colour
(:func:`radioguide.tracking.face.probe_likeness`: tissue is saturated red to yellow).

Without the stripe nothing else tells the probe's direction either, and the marker sits nearly
as far from the back face as from the front: read end for end, the features put the back face
where the front end should be, and it is an end too. That reading is posed as well and its
ends compete; the back face is told from the front by the tether on its axis beyond it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.marker.design import MarkerDesign
from radioguide.tracking.face import probe_likeness
from radioguide.tracking.pose import PoseEstimate, stripe_score

__all__ = ["shift_by_tip_end", "tip_end_score"]

_SIDE = np.linspace(-1.1, 1.1, 23)  # angles about the camera-facing generator, rad
_INSIDE_MM = np.linspace(0.4, 1.6, 4)  # how far inside the front end the side is sampled
_CABLE_MM = np.linspace(2.0, 10.0, 9)  # beyond the end on the axis, where a back face's tether runs
_MIN_SAMPLES = 12  # in the image, on each side of the end
_MIN_SCORE = 0.6  # the shift kept must look like an end this clearly...
_MARGIN = 0.3  # ...and this much more than any other shift
_MAX_SHIFT = 4  # rows either way


def tip_end_score(cam: PinholeCamera, design: MarkerDesign, R: NDArray[np.float64],
                  tvec: NDArray[np.float64], rgb: NDArray[np.uint8]) -> float:
    """How much the image looks like the probe's front end where a pose puts it, in [-1, 1].

    The camera-facing side of the cylinder is sampled 0.4-1.6 mm inside the front face and
    as far beyond it (on the cylinder carried on past the tip), and the axis 2-10 mm beyond it
    (where a back face's tether would run); beyond points that fall on the front face's own
    image are left out (a face seen at an angle covers them).

    Args:
        cam: The camera.
        design: The marker.
        R: (3, 3) rotation of ``T_cam_probe``.
        tvec: (3,) its translation, mm.
        rgb: (H, W, 3) uint8 RGB image.

    Returns:
        The share of probe-like pixels inside minus the larger share beyond, on the rim or
        on the axis (the axis only with three samples in the image); NaN when the inside or
        the rim beyond has fewer than 12.
    """
    eye = -R.T @ tvec  # the camera centre in frame P
    phis = math.atan2(eye[1], eye[0]) + _SIDE
    r = design.radius_mm
    ring = np.column_stack([r * np.cos(phis), r * np.sin(phis)])
    inside = np.array([[x, y, -z] for z in _INSIDE_MM for x, y in ring])
    beyond = np.vstack([[[x, y, z] for z in _INSIDE_MM for x, y in ring],
                        [[0.0, 0.0, z] for z in _CABLE_MM]])
    face = np.column_stack([r * np.cos(np.linspace(0, 2 * math.pi, 48, endpoint=False)),
                            r * np.sin(np.linspace(0, 2 * math.pi, 48, endpoint=False)),
                            np.zeros(48)])
    cam_pts = np.vstack([inside, beyond, face]) @ R.T + tvec
    if np.any(cam_pts[:, 2] <= 1.0):
        return math.nan
    uv = cam.project(cam_pts)
    n, m = len(inside), len(beyond)
    hull = uv[n + m:].reshape(-1, 1, 2).astype(np.float32)
    off_face = np.array([cv2.pointPolygonTest(hull, (float(u), float(v)), True) < -1.0
                         for u, v in uv[n:n + m]])
    h, w = rgb.shape[:2]
    ij = np.round(uv[:n + m]).astype(int)
    in_image = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    use = in_image & np.concatenate([np.ones(n, bool), off_face])
    parts = (slice(0, n), slice(n, n + m - len(_CABLE_MM)), slice(n + m - len(_CABLE_MM), n + m))
    if use[parts[0]].sum() < _MIN_SAMPLES or use[parts[1]].sum() < _MIN_SAMPLES:
        return math.nan
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[ij[use, 1], ij[use, 0]][:, None]),
                       cv2.COLOR_RGB2HSV)[:, 0]
    probe = np.zeros(n + m)
    probe[use] = probe_likeness(hsv)
    inside_share, rim_share = (float(probe[p][use[p]].mean()) for p in parts[:2])
    # the back face has the tether on its axis beyond it, the front end nothing
    cable = parts[2]
    cable_share = float(probe[cable][use[cable]].mean()) if use[cable].sum() >= 3 else 0.0
    return inside_share - max(rim_share, cable_share)


def shift_by_tip_end(cam: PinholeCamera, design: MarkerDesign, est: PoseEstimate,
                     green_mask: NDArray[np.bool_], rgb: NDArray[np.uint8]
                     ) -> PoseEstimate | None:
    """The pose shifted by the whole rows whose front end the image shows, if one clearly does.

    Args:
        cam: The camera.
        design: The marker.
        est: A pose the stripe does not confirm.
        green_mask: (H, W) the image's green pixels.
        rgb: (H, W, 3) uint8 RGB image.

    Returns:
        The shifted pose (its features relabelled by as many rows), its ``stripe`` set to the
        end's margin over the next best shift; None when no shift keeps every feature on the
        marker and shows an end clearly, or when the shifted pose's stripe is seen elsewhere.
    """
    R, _ = cv2.Rodrigues(est.rvec)
    scores = _shift_scores(cam, design, R, est.tvec, est.model_points, rgb)
    if not scores:
        return None
    best = max(scores, key=lambda k: scores[k])
    rest = max((s for k, s in scores.items() if k != best), default=-1.0)
    flipped = _flipped(cam, design, est)
    if flipped is not None:  # the probe turned end for end fits as well: its ends compete
        rest = max(rest, *_shift_scores(cam, design, *flipped, rgb).values(), -1.0)
    if scores[best] < _MIN_SCORE or scores[best] - rest < _MARGIN:
        return None
    tvec = est.tvec + best * design.square_mm * R[:, 2]
    if stripe_score(cam, design, est.rvec, tvec, green_mask) < -0.1:  # the stripe is elsewhere
        return None
    model = est.model_points - [0.0, 0.0, best * design.square_mm]
    return PoseEstimate(est.rvec.copy(), tvec, est.image_points, model, est.kinds,
                        est.reproj_err_px, float(scores[best] - rest))


def _shift_scores(cam: PinholeCamera, design: MarkerDesign, R: NDArray[np.float64],
                  tvec: NDArray[np.float64], model: NDArray[np.float64],
                  rgb: NDArray[np.uint8]) -> dict[int, float]:
    """:func:`tip_end_score` of the pose shifted by every row count that keeps it on the marker.

    ``model`` is (N, 3) the pose's features in frame P; shifts whose score is NaN are left out.
    """
    rows = np.round((-model[:, 2] - design.row_depth(0)) / design.square_mm)
    scores: dict[int, float] = {}
    for k in range(-_MAX_SHIFT, _MAX_SHIFT + 1):
        if rows.min() + k < 0 or rows.max() + k > design.rows - 1:
            continue
        s = tip_end_score(cam, design, R, tvec + k * design.square_mm * R[:, 2], rgb)
        if math.isfinite(s):
            scores[k] = s
    return scores


def _flipped(cam: PinholeCamera, design: MarkerDesign, est: PoseEstimate
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
    """The pose of the same features read with the probe turned end for end, if it fits.

    Without the stripe nothing but the probe's ends tells its direction, and the marker sits
    nearly as far from the back face as from the front: the body's back face, carried onto
    the front end's place, is an end too. The features are relabelled by a half turn about
    line 0's radial direction (a line keeps its kind, the rows run the other way) and posed
    by SQPnP (G. Terzakis and M. Lourakis, "A consistently fast and globally optimal solution
    to the perspective-n-point problem", ECCV 2020).

    Returns:
        ``(R, tvec, model)`` when the flipped pose fits about as well as ``est``, else None.
    """
    x, y, z = est.model_points.T
    two = 2.0 * design.line_angle(0)
    model = np.column_stack([math.cos(two) * x + math.sin(two) * y,
                             math.sin(two) * x - math.cos(two) * y,
                             -z - 2.0 * design.row_depth(0)
                             - (design.rows - 1) * design.square_mm])
    if len(model) < 4:
        return None
    ok, rvec, tvec = cv2.solvePnP(model, est.image_points, cam.K, cam.dist,
                                  flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(model, est.image_points, cam.K, cam.dist, rvec, tvec)
    proj, _ = cv2.projectPoints(model, rvec, tvec, cam.K, cam.dist)
    err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - est.image_points) ** 2, axis=1))))
    if err > max(2.0 * est.reproj_err_px, est.reproj_err_px + 0.5):
        return None
    R, _ = cv2.Rodrigues(rvec)
    return R, tvec.reshape(3), model
