"""Keep the gamma map on the tissue when the camera moves: frame-to-reference registration.

ORB features of the reference frame (E. Rublee et al., "ORB: an efficient alternative to SIFT
or SURF", ICCV 2011) are lifted to 3D with the reference depth; each new frame's features are
matched to them (Hamming distance, Lowe's ratio test) and the camera pose is found with
``cv2.solvePnPRansac`` and refined with LM on the inliers. Tools move and are masked out of the
reference; RANSAC rejects what is left of them. As the camera drifts away from the reference,
fewer of its features match: a registered frame can then join as a keyframe (:meth:`add_view`),
its features lifted with its own depth and brought into the reference frame, so the tissue
it shows newly is matched too. Given the frame's own surface, the pose is then refined on the
inliers' reprojections and on their depth in that surface together (robust least squares):
a shallow view of tissue leaves the pose's tilt and its shift across the view nearly
interchangeable in the reprojections alone, and the errors of keyframe points, which carry
their keyframe's pose error, added up along a pan (issue 25: on the phantom's 150 mm pans the
registration's p90 at the sensing point went from 1.2-5.0 to 1.2-3.0 mm over four seeds).

Tissue is low in contrast, so corners are taken at a low FAST threshold (ORB keeps the
strongest by their Harris score); at ORB's default the phantom's views gave 71-312 tissue
corners and three pans of eight were lost. A frame is matched against the features its last
registered pose sees (with a margin), not every keyframe's of the pan.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from radioguide.geometry.se3 import invert_transform, make_transform
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["FrameAnchor"]

_VIEW_MARGIN = 0.25  # a frame matches the features within its last pose's image widened by this


class FrameAnchor:
    """Registration of frames to a reference view of the (still) tissue.

    Args:
        reference_rgb: (H, W, 3) RGB reference frame.
        surface: Its surface (depth in the reference camera).
        tissue_mask: Optional (H, W) pixels that are tissue (tools excluded).
        n_features: ORB features per frame.
        fast_threshold: ORB's FAST corner threshold (grey levels). Tissue is low in contrast:
            with ORB's default of 20 one phantom scene gave 71 corners on its tissue (and 580
            on the probe's marker, masked out), too few to register a pan; with 5 the budget is
            met and ORB keeps the strongest corners by their Harris score. (The budget is 1000:
            with 2000 a registration took 50 ms at 480 x 384, half of it matching.)
        min_inliers: Fewest RANSAC inliers for a pose.
        depth_sigma: 1-sigma of a surface's depth as a fraction of it (stereo at 110 mm with
            a 5 mm baseline and a tenth of a pixel of disparity noise: 0.6 % at 480 px wide),
            weighing the depth against ``pixel_sigma`` of reprojection in :meth:`register`.
        pixel_sigma: 1-sigma of a feature's position, px.
    """

    def __init__(self, reference_rgb: NDArray[np.uint8], surface: SurfaceEstimate,
                 tissue_mask: NDArray[np.bool_] | None = None, n_features: int = 1000,
                 fast_threshold: int = 5, min_inliers: int = 30, depth_sigma: float = 0.006,
                 pixel_sigma: float = 0.5) -> None:
        self.camera = surface.camera
        self.min_inliers = min_inliers
        self.depth_sigma, self.pixel_sigma = depth_sigma, pixel_sigma
        self._orb = cv2.ORB.create(n_features, fastThreshold=fast_threshold)
        self._matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        mask = surface.valid if tissue_mask is None else surface.valid & tissue_mask
        self._desc, self._xyz = self._lift(reference_rgb, surface, mask)
        self._n_reference = len(self._xyz)
        self._views: list[int] = []  # features added per keyframe, oldest first
        self._rvec: NDArray[np.float64] | None = None
        self._tvec: NDArray[np.float64] | None = None
        self._tracking = False  # the last frame registered (its pose picks the features)
        self.last_inliers = 0

    @property
    def n_features(self) -> int:
        """Features lifted to 3D: the reference view's and the kept keyframes'."""
        return len(self._xyz)

    @property
    def n_keyframes(self) -> int:
        """Keyframes added (besides the reference) and still kept."""
        return len(self._views)

    def _lift(self, rgb: NDArray[np.uint8], surface: SurfaceEstimate,
              mask: NDArray[np.bool_]) -> tuple[NDArray[np.uint8] | None, NDArray[np.float64]]:
        """ORB descriptors and camera-frame 3D points of a frame's features with depth."""
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        kps, desc = self._orb.detectAndCompute(gray, mask.astype(np.uint8) * 255)
        pts = np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2)
        iu = np.clip(np.round(pts).astype(int), 0, [surface.camera.width - 1,
                                                    surface.camera.height - 1])
        z = surface.depth[iu[:, 1], iu[:, 0]].astype(np.float64) if len(pts) else np.zeros(0)
        ok = z > 0
        if desc is None or not ok.any():
            return None, np.zeros((0, 3))
        return desc[ok], self.camera.backproject(pts[ok], z[ok])

    def add_view(self, rgb: NDArray[np.uint8], surface: SurfaceEstimate,
                 T_ref_cam: NDArray[np.float64], tissue_mask: NDArray[np.bool_] | None = None,
                 max_views: int = 4) -> int:
        """Add a registered frame's features as a keyframe.

        Args:
            rgb: (H, W, 3) RGB frame.
            surface: Its depth (in its own camera).
            T_ref_cam: (4, 4) its registration (current camera to reference camera).
            tissue_mask: Optional (H, W) tissue pixels (tools excluded).
            max_views: Keyframes kept besides the reference (the oldest goes first).

        Returns:
            Features added.
        """
        mask = surface.valid if tissue_mask is None else surface.valid & tissue_mask
        desc, xyz = self._lift(rgb, surface, mask)
        if desc is None or self._desc is None:
            return 0
        xyz_ref = xyz @ T_ref_cam[:3, :3].T + T_ref_cam[:3, 3]
        if len(self._views) >= max_views:
            start, n = self._n_reference, self._views.pop(0)
            keep = np.r_[0:start, start + n:len(self._xyz)]
            self._desc, self._xyz = self._desc[keep], self._xyz[keep]
        self._desc = np.vstack([self._desc, desc])
        self._xyz = np.vstack([self._xyz, xyz_ref])
        self._views.append(len(xyz_ref))
        return len(xyz_ref)

    def register(self, rgb: NDArray[np.uint8], tool_mask: NDArray[np.bool_] | None = None,
                 surface: SurfaceEstimate | None = None) -> NDArray[np.float64] | None:
        """``T_ref_cam`` of a frame (current camera to reference camera), or None when lost.

        Args:
            rgb: (H, W, 3) RGB frame.
            tool_mask: Optional (H, W) pixels of instruments, where no feature is taken (they
                move with the tools, and a marked probe's high-contrast pattern would take a
                share of the features); nor within ORB's patch radius (15 px) of them.
            surface: Optional surface of this frame (its own camera): the pose is refined on
                the inliers' depth there too (module docstring).

        :attr:`last_inliers` then holds the RANSAC inliers (0 when lost early).
        """
        self.last_inliers = 0
        tracking, self._tracking = self._tracking, False  # until this frame registers
        if self._desc is None or len(self._desc) < self.min_inliers:
            return None
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        mask = None
        if tool_mask is not None:
            near_tool = cv2.dilate(np.asarray(tool_mask, np.uint8), np.ones((31, 31), np.uint8))
            mask = (near_tool == 0).astype(np.uint8) * 255
        kps, desc = self._orb.detectAndCompute(gray, mask)
        if desc is None or len(kps) < self.min_inliers:
            return None
        candidates = self._in_view() if tracking else None
        train = self._desc if candidates is None else self._desc[candidates]
        pairs = self._matcher.knnMatch(desc, train, k=2)
        good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < 0.8 * p[1].distance]
        if len(good) < self.min_inliers:
            return None
        picked = np.array([m.trainIdx for m in good], np.intp)
        obj = self._xyz[picked if candidates is None else candidates[picked]]
        img = np.array([kps[m.queryIdx].pt for m in good], dtype=np.float64)
        cam = self.camera
        rvec0, tvec0 = self._rvec, self._tvec
        guess = rvec0 is not None and tvec0 is not None
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            obj, img, cam.K, cam.dist,
            None if rvec0 is None else rvec0.copy(), None if tvec0 is None else tvec0.copy(),
            useExtrinsicGuess=guess, iterationsCount=200, reprojectionError=2.0,
            flags=cv2.SOLVEPNP_ITERATIVE)
        self.last_inliers = 0 if inl is None else len(inl)
        if not ok or inl is None or len(inl) < self.min_inliers:
            return None
        idx = inl.ravel()
        rvec, tvec = cv2.solvePnPRefineLM(obj[idx], img[idx], cam.K, cam.dist, rvec, tvec)
        if surface is not None:
            rvec, tvec = _with_depth(obj[idx], img[idx], surface, rvec.reshape(3),
                                     tvec.reshape(3), self.pixel_sigma, self.depth_sigma)
        self._rvec, self._tvec = rvec.reshape(3), tvec.reshape(3)
        self._tracking = True
        R, _ = cv2.Rodrigues(rvec)
        return invert_transform(make_transform(R, tvec.reshape(3)))  # T_cam_ref -> T_ref_cam

    def _in_view(self) -> NDArray[np.intp] | None:
        """Indices of the features the next frame may show (None: all of them).

        Those in front of the last registered camera, within its image widened by
        ``_VIEW_MARGIN`` each way; all when too few are there. :meth:`register` asks only
        after a frame that registered. A pan's keyframes hold thousands of features the camera
        has left behind; matching against them costs time and only adds chances of a wrong
        match.
        """
        if self._rvec is None or self._tvec is None:
            return None
        R, _ = cv2.Rodrigues(self._rvec)
        cam = self.camera
        px = cam.project(self._xyz @ R.T + self._tvec)  # NaN behind the camera
        mu, mv = _VIEW_MARGIN * cam.width, _VIEW_MARGIN * cam.height
        with np.errstate(invalid="ignore"):
            keep = np.flatnonzero((px[:, 0] >= -mu) & (px[:, 0] <= cam.width + mu)
                                  & (px[:, 1] >= -mv) & (px[:, 1] <= cam.height + mv))
        return keep if len(keep) >= 4 * self.min_inliers else None


def _with_depth(obj: NDArray[np.float64], img: NDArray[np.float64], surface: SurfaceEstimate,
                rvec: NDArray[np.float64], tvec: NDArray[np.float64], pixel_sigma: float,
                depth_sigma: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A pose refined on the inliers' reprojections and their depth in the frame's surface.

    Args:
        obj: (K, 3) the inliers' reference-frame points, mm.
        img: (K, 2) their pixels in the frame.
        surface: The frame's surface.
        rvec: (3,) the PnP pose's rotation (reference to camera, Rodrigues).
        tvec: (3,) its translation, mm.
        pixel_sigma: Reprojection 1-sigma, px.
        depth_sigma: Depth 1-sigma as a fraction of the depth.

    Returns:
        The refined ``(rvec, tvec)``; the PnP pose when fewer than 10 inliers have depth.
    """
    cam = surface.camera
    iu = np.clip(np.round(img).astype(int), 0, [cam.width - 1, cam.height - 1])
    z = surface.depth[iu[:, 1], iu[:, 0]].astype(np.float64)
    has = z > 0
    if has.sum() < 10:
        return rvec, tvec
    z_sigma = depth_sigma * z[has]

    def residuals(x: NDArray[np.float64]) -> NDArray[np.float64]:
        proj, _ = cv2.projectPoints(obj, x[:3], x[3:], cam.K, cam.dist)
        R, _ = cv2.Rodrigues(x[:3])
        z_cam = obj[has] @ R[2] + x[5]
        return np.concatenate([((proj.reshape(-1, 2) - img) / pixel_sigma).ravel(),
                               (z_cam - z[has]) / z_sigma])

    # soft_l1 beyond 3 sigma: a feature on a depth edge or a wrong depth counts little
    fit = least_squares(residuals, np.concatenate([rvec, tvec]), loss="soft_l1", f_scale=3.0)
    return fit.x[:3].copy(), fit.x[3:].copy()
