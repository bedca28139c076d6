"""Tissue surface by structure from motion over a laparoscope sweep (the thesis's method, ch. 3).

COLMAP's incremental pipeline through ``pycolmap`` (J. L. Schonberger and J.-M. Frahm,
"Structure-from-motion revisited", CVPR 2016): SIFT features, exhaustive matching, incremental
mapping with the calibrated intrinsics held fixed. A monocular reconstruction has no scale; it
is made metric from the stereo baseline (the right images of the sweep reconstructed with the
left ones: the calibrated baseline over the reconstructed left-right camera distance, median
over the pairs) or, with one camera, from the probe tracked in the sweep
(:mod:`radioguide.surface.probe_scale`, thesis §3.2.6). The points are expressed in the first
left camera's frame and splatted into its image as a sparse depth map; :func:`densified`
fills it between the points for a fixed surface of ``run``.

``pycolmap`` is an optional dependency (``pip install radioguide[sfm]``).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError, DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import make_transform
from radioguide.geometry.stereo import StereoRig
from radioguide.surface.depth_map import SurfaceEstimate

__all__ = ["SfmConfig", "SfmResult", "densified", "reconstruct_sweep", "without_probe"]


@dataclass(frozen=True)
class SfmConfig:
    """Reconstruction settings.

    Attributes:
        max_features: SIFT features per image.
        min_depth_mm: Points nearer the reference camera are dropped.
        max_reprojection_px: Points with a larger mean reprojection error are dropped.
        threads: CPU threads for COLMAP (-1: all).
        seed: COLMAP's random seed (reproducible reconstructions).
    """

    max_features: int = 4000
    min_depth_mm: float = 5.0
    max_reprojection_px: float = 2.0
    threads: int = -1
    seed: int = 0


@dataclass
class SfmResult:
    """A metric reconstruction in the first left camera's frame.

    Attributes:
        points_mm: (N, 3) tissue points, mm, first left camera frame.
        colours: (N, 3) uint8 RGB of the points.
        surface: Sparse depth map of the first left image (splatted points).
        n_images: Images given.
        n_registered: Images COLMAP registered.
        scale_mm_per_unit: Reconstruction units to mm.
        scale_source: ``"stereo baseline"``, ``"tracked probe (N frames)"`` or
            ``"none (unit scale)"``.
        T_cam_world: Index of each registered left image -> (4, 4) its pose (world to
            camera, reconstruction units).
    """

    points_mm: NDArray[np.float64]
    colours: NDArray[np.uint8]
    surface: SurfaceEstimate
    n_images: int
    n_registered: int
    scale_mm_per_unit: float
    scale_source: str
    T_cam_world: dict[int, NDArray[np.float64]] = field(default_factory=dict)


def _opencv_params(cam: PinholeCamera) -> str:
    k = cam.K
    d = np.zeros(4)
    d[: min(4, len(cam.dist))] = cam.dist[:4]
    return ",".join(f"{v:.10g}" for v in (k[0, 0], k[1, 1], k[0, 2], k[1, 2], *d))


def _pose(image: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(R, t)`` of ``cam_from_world`` for a pycolmap image (property or method by version)."""
    cfw = image.cam_from_world  # type: ignore[attr-defined]
    cfw = cfw() if callable(cfw) else cfw
    return np.asarray(cfw.rotation.matrix(), dtype=np.float64), np.asarray(
        cfw.translation, dtype=np.float64)


def _splat(points: NDArray[np.float64], cam: PinholeCamera) -> NDArray[np.float32]:
    """Nearest-point z-buffer of camera-frame points in the camera's image."""
    depth = np.zeros((cam.height, cam.width), np.float32)
    px = cam.project(points)
    ok = cam.in_image(px)
    if not ok.any():
        return depth
    u = np.floor(px[ok, 0] + 0.5).astype(np.intp)
    v = np.floor(px[ok, 1] + 0.5).astype(np.intp)
    z = points[ok, 2].astype(np.float32)
    order = np.argsort(-z)  # far first, so the nearest point is written last
    depth[v[order], u[order]] = z[order]
    return depth


def reconstruct_sweep(lefts: list[NDArray[np.uint8]], rig: StereoRig | PinholeCamera,
                      rights: list[NDArray[np.uint8]] | None = None,
                      config: SfmConfig | None = None,
                      work_dir: str | Path | None = None,
                      probe_poses: list[NDArray[np.float64]] | None = None) -> SfmResult:
    """Reconstruct the tissue from a sweep of left images (and optionally their right pairs).

    Args:
        lefts: (H, W, 3) RGB left images of a moving laparoscope over still tissue.
        rig: The stereo calibration (left intrinsics; baseline for the scale), or one camera.
        rights: The matching right images (metric scale; needs the rig).
        config: Settings.
        work_dir: Folder for COLMAP's database and images (a temporary one by default).
        probe_poses: Without ``rights``: the probe's tracked pose in each left image (mm; NaN
            where not tracked), held still against the tissue for the metric scale. Neither
            leaves the scale at 1.

    Returns:
        The reconstruction.

    Raises:
        ConfigError: If pycolmap is not installed.
        DataError: With fewer than three images, when COLMAP registers too few of them, or
            when the probe gives no scale.
    """
    try:
        import pycolmap
    except ImportError as exc:
        raise ConfigError("SfM needs pycolmap: pip install 'radioguide[sfm]'") from exc
    cfg = config or SfmConfig()
    if len(lefts) < 3:
        raise DataError("SfM needs at least three images of the sweep")
    if rights is not None and len(rights) != len(lefts):
        raise DataError(f"{len(lefts)} left but {len(rights)} right images")
    if rights is not None and not isinstance(rig, StereoRig):
        raise DataError("right images need the stereo rig's calibration")
    if probe_poses is not None and len(probe_poses) != len(lefts):
        raise DataError(f"{len(lefts)} left images but {len(probe_poses)} probe poses")
    camera = rig.left if isinstance(rig, StereoRig) else rig
    with tempfile.TemporaryDirectory(prefix="radioguide_sfm_") as tmp:
        root = Path(work_dir) if work_dir is not None else Path(tmp)
        images = root / "images"
        (images / "left").mkdir(parents=True, exist_ok=True)
        db = root / "database.db"
        if db.exists():
            db.unlink()
        groups = [("left", lefts, camera)]
        if rights is not None and isinstance(rig, StereoRig):
            (images / "right").mkdir(exist_ok=True)
            groups.append(("right", rights, rig.right))
        extraction = pycolmap.FeatureExtractionOptions()
        extraction.num_threads = cfg.threads
        extraction.sift.max_num_features = cfg.max_features
        for name, imgs, cam in groups:
            names = []
            for i, rgb in enumerate(imgs):
                rel = f"{name}/{i:04d}.png"
                cv2.imwrite(str(images / rel), np.ascontiguousarray(rgb[..., ::-1]))
                names.append(rel)
            reader = pycolmap.ImageReaderOptions()
            reader.camera_model = "OPENCV"
            reader.camera_params = _opencv_params(cam)
            pycolmap.extract_features(db, images, image_names=names,
                                      camera_mode=pycolmap.CameraMode.SINGLE,
                                      reader_options=reader, extraction_options=extraction,
                                      device=pycolmap.Device.cpu)
        matching = pycolmap.FeatureMatchingOptions()
        matching.num_threads = cfg.threads
        pycolmap.match_exhaustive(db, matching_options=matching, device=pycolmap.Device.cpu)
        opts = pycolmap.IncrementalPipelineOptions()
        opts.ba_refine_focal_length = False
        opts.ba_refine_principal_point = False
        opts.ba_refine_extra_params = False
        opts.num_threads = cfg.threads
        opts.random_seed = cfg.seed
        opts.multiple_models = False
        out = root / "sparse"
        out.mkdir(exist_ok=True)
        models = pycolmap.incremental_mapping(db, images, out, options=opts)
        if not models:
            raise DataError("SfM failed: COLMAP registered no image pair (too little texture "
                            "or motion?)")
        rec = max(models.values(), key=lambda r: r.num_reg_images())
        return _to_result(rec, rig, len(lefts) + (len(rights) if rights else 0), cfg,
                          probe_poses)


def _to_result(rec: object, rig: StereoRig | PinholeCamera, n_images: int, cfg: SfmConfig,
               probe_poses: list[NDArray[np.float64]] | None) -> SfmResult:
    poses = {img.name: _pose(img) for img in rec.images.values()  # type: ignore[attr-defined]
             if img.has_pose}
    ref_name = min((n for n in poses if n.startswith("left/")), default=None)
    if ref_name is None or len(poses) < 3:
        raise DataError(f"SfM registered only {len(poses)} images")
    R0, t0 = poses[ref_name]
    scale, source = 1.0, "none (unit scale)"
    ratios = []
    for name, (R, t) in poses.items():
        mate = name.replace("left/", "right/")
        if name.startswith("left/") and mate in poses:
            c_l = -R.T @ t
            Rr, tr = poses[mate]
            c_r = -Rr.T @ tr
            dist = float(np.linalg.norm(c_l - c_r))
            if dist > 0 and isinstance(rig, StereoRig):
                ratios.append(rig.baseline_mm / dist)
    left_poses = {int(name[5:].split(".")[0]): make_transform(R, t)
                  for name, (R, t) in poses.items() if name.startswith("left/")}
    if ratios:
        scale, source = float(np.median(ratios)), "stereo baseline"
    elif probe_poses is not None:
        from radioguide.surface.probe_scale import scale_from_probe

        found = scale_from_probe(left_poses, dict(enumerate(probe_poses)))
        scale, source = found.mm_per_unit, f"tracked probe ({found.frames} frames)"
    pts, cols = [], []
    for p in rec.points3D.values():  # type: ignore[attr-defined]
        if p.error <= cfg.max_reprojection_px:
            pts.append(p.xyz)
            cols.append(p.color)
    world = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    cam_pts = (world @ R0.T + t0) * scale
    keep = cam_pts[:, 2] > cfg.min_depth_mm
    cam_pts = cam_pts[keep]
    colours = np.asarray(cols, dtype=np.uint8).reshape(-1, 3)[keep]
    camera = rig.left if isinstance(rig, StereoRig) else rig
    surface = SurfaceEstimate(_splat(cam_pts, camera), camera, "sfm")
    return SfmResult(cam_pts, colours, surface, n_images, len(poses), scale, source, left_poses)


def densified(surface: SurfaceEstimate, reach_px: float = 30.0) -> SurfaceEstimate:
    """A sparse depth map filled in between its points (linear over their triangulation).

    Args:
        surface: The sparse surface (e.g. :attr:`SfmResult.surface`).
        reach_px: Pixels farther than this from every point stay unknown (holes and the
            outside of the points are not bridged).

    Returns:
        The dense surface (method ``sfm``).
    """
    from scipy.interpolate import LinearNDInterpolator

    known = surface.depth > 0
    if known.sum() < 3:
        return surface
    v, u = np.nonzero(known)
    fill = LinearNDInterpolator(np.column_stack([u, v]), surface.depth[known])
    near = cv2.distanceTransform((~known).astype(np.uint8), cv2.DIST_L2, 5) <= reach_px
    vv, uu = np.nonzero(near)
    depth = np.zeros_like(surface.depth)
    depth[vv, uu] = np.nan_to_num(fill(np.column_stack([uu, vv])), nan=0.0)
    return SurfaceEstimate(depth, surface.camera, surface.method)


def without_probe(result: SfmResult, T_ref_probe: NDArray[np.float64], reach_mm: float = 12.0,
                  behind_mm: float = 60.0) -> SfmResult:
    """The reconstruction without the points on a probe held still in the sweep.

    A probe still against the tissue is reconstructed with it; as a fixed surface it would be
    hit by the probe's own later rays. Points within ``reach_mm`` of its axis, from
    ``behind_mm`` behind the tip (the body, the grasper's jaws) to 2 mm in front, are dropped.

    Args:
        result: The reconstruction.
        T_ref_probe: (4, 4) the probe's pose in the reference (first registered left) camera.
        reach_mm: Distance from the axis within which points go, mm.
        behind_mm: How far behind the tip, mm.

    Returns:
        The reconstruction with those points gone and its surface splatted again.
    """
    rel = (result.points_mm - T_ref_probe[:3, 3]) @ T_ref_probe[:3, :3]  # probe frame
    on_probe = ((rel[:, 2] > -behind_mm) & (rel[:, 2] < 2.0)
                & (np.hypot(rel[:, 0], rel[:, 1]) < reach_mm))
    camera = result.surface.camera
    points = result.points_mm[~on_probe]
    surface = SurfaceEstimate(_splat(points, camera), camera, "sfm")
    return replace(result, points_mm=points, colours=result.colours[~on_probe], surface=surface)
