"""Following the marker's features from the last frame by optical flow (the tracker's fallback).

When detection fails (glare, blur, a smudge over the marker), the last frame's features and
the predicted images of the others facing the camera are followed with pyramidal Lucas-Kanade
(``cv2.calcOpticalFlowPyrLK``, checked forward and backward) and the pose is solved again.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import rotation_angle
from radioguide.marker.design import MarkerDesign
from radioguide.tracking.pose import PoseEstimate, facing_cosines

__all__ = ["follow_features"]


def _flow_seeds(camera: PinholeCamera, design: MarkerDesign, last: PoseEstimate
                ) -> tuple[NDArray, NDArray, NDArray]:
    """The last frame's features plus the predicted image of the others facing the camera.

    Features hidden in the last frame are so picked up again when they reappear (the role
    of the thesis's per-unit homography).
    """
    model, img, kinds = [last.model_points], [last.image_points], [last.kinds]
    for kind in ("dot", "vertex"):
        pts = design.points(kind)
        known = np.all(np.isclose(pts[:, None], last.model_points[None]), axis=2).any(axis=1)
        new = ~known & (facing_cosines(pts, last.rvec, last.tvec) > 0.5)
        if np.any(new):
            proj, _ = cv2.projectPoints(pts[new], last.rvec, last.tvec, camera.K,
                                        camera.dist)
            model.append(pts[new])
            img.append(proj.reshape(-1, 2))
            kinds.append(np.array([kind] * int(new.sum())))
    return np.vstack(model), np.vstack(img), np.concatenate(kinds)


def follow_features(camera: PinholeCamera, design: MarkerDesign, last: PoseEstimate | None,
                    last_gray: NDArray[np.uint8] | None, gray: NDArray[np.uint8]
                    ) -> PoseEstimate | None:
    """Follow the last frame's features with pyramidal LK (forward-backward checked), re-pose.

    Six or more followed features are posed iteratively from the last pose; four or five on
    one plane (a two-line unit) with IPPE, keeping the solution nearest the last pose.

    Args:
        camera: The camera.
        design: The marker.
        last: The last frame's pose and its features (None: nothing to follow).
        last_gray: (H, W) the last frame, grey.
        gray: (H, W) this frame, grey.

    Returns:
        The pose from the followed features (its stripe score the last one's), or None.
    """
    if last is None or last_gray is None or len(last.image_points) < 4:
        return None
    model, seeds, kinds = _flow_seeds(camera, design, last)
    p0 = seeds.astype(np.float32).reshape(-1, 1, 2)
    lk = {"winSize": (21, 21), "maxLevel": 3,
          "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}
    p1, st, _ = cv2.calcOpticalFlowPyrLK(last_gray, gray, p0, None, **lk)
    p0b, stb, _ = cv2.calcOpticalFlowPyrLK(gray, last_gray, p1, None, **lk)
    fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1)
    good = (st.ravel() == 1) & (stb.ravel() == 1) & (fb < 0.5)
    if good.sum() < 4:
        return None
    obj, img = model[good], p1.reshape(-1, 2)[good].astype(np.float64)
    if len(obj) >= 6:
        ok, rv, tv = cv2.solvePnP(obj, img, camera.K, camera.dist,
                                  last.rvec.copy(), last.tvec.copy(), useExtrinsicGuess=True,
                                  flags=cv2.SOLVEPNP_ITERATIVE)
    else:
        centred = obj - obj.mean(0)
        if np.linalg.svd(centred, compute_uv=False)[-1] > 1e-6 * design.radius_mm:
            return None  # too few points off one plane
        n, rvs, tvs, _ = cv2.solvePnPGeneric(obj, img, camera.K, camera.dist,
                                             flags=cv2.SOLVEPNP_IPPE)
        if n == 0:
            return None
        R_last, _ = cv2.Rodrigues(last.rvec)
        k = min(range(n), key=lambda m: rotation_angle(cv2.Rodrigues(rvs[m])[0].T @ R_last))
        ok, rv, tv = True, rvs[k], tvs[k]
    rv, tv = np.asarray(rv).reshape(3), np.asarray(tv).reshape(3)
    if not ok or not np.all(np.isfinite(tv)) or tv[2] <= 0:
        return None
    proj, _ = cv2.projectPoints(obj, rv, tv, camera.K, camera.dist)
    err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    return PoseEstimate(rv, tv, img, obj, kinds[good], err, last.stripe)
