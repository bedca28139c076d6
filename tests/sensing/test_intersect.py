import math

import numpy as np
import pytest

from radioguide.geometry.camera import PinholeCamera
from radioguide.sensing import (
    PoseUncertainty,
    collimator_footprint,
    intersect_point_cloud,
    intersect_surface,
)
from radioguide.surface import StereoDepth, SurfaceEstimate

CAM = PinholeCamera.from_fov(320, 256, 80.0, dist=[-0.1, 0.02, 0, 0, 0])


def _plane_depth(normal, point) -> np.ndarray:
    """Exact depth map of the plane n . (x - p) = 0 seen by CAM."""
    n, p = np.asarray(normal, float), np.asarray(point, float)
    rays = CAM.pixel_rays()
    z = (n @ p) / (rays @ n)
    return np.where(z > 0, z, 0).astype(np.float32)


def _ray_plane(tip, axis, normal, point) -> np.ndarray:
    n = np.asarray(normal, float)
    t = n @ (np.asarray(point) - tip) / (n @ axis)
    return tip + t * axis


@pytest.mark.parametrize("seed", range(5))
def test_ray_march_meets_an_analytic_plane(seed):
    rng = np.random.default_rng(seed)
    normal = np.array([rng.normal(0, 0.3), rng.normal(0, 0.3), -1.0])
    normal /= np.linalg.norm(normal)
    point = np.array([0, 0, rng.uniform(90, 130)])
    surf = SurfaceEstimate(_plane_depth(normal, point), CAM, "plane")
    tip = np.array([rng.uniform(-15, 15), rng.uniform(-10, 10), rng.uniform(50, 70)])
    axis = np.array([rng.normal(0, 0.2), rng.normal(0, 0.2), 1.0])
    axis /= np.linalg.norm(axis)
    res = intersect_surface(surf, tip, axis)
    truth = _ray_plane(tip, axis, normal, point)
    assert res.found
    # bilinear interpolation of an exact plane map errs by the plane's curvature in the image
    assert np.linalg.norm(res.point_mm - truth) < 0.05
    assert np.linalg.norm(res.pixel_left - CAM.project(truth)) < 0.1
    assert res.distance_mm == pytest.approx(np.linalg.norm(truth - tip), abs=0.05)
    cloud = intersect_point_cloud(surf.points(), tip, axis, radius_mm=1.0, surface=surf)
    assert cloud.found and np.linalg.norm(cloud.point_mm - truth) < 0.3


def test_phantom_intersection_from_its_exact_depth(vga_like):
    scene, frames = vga_like
    for f in frames:
        t = f.truth
        if not np.all(np.isfinite(t.intersection_mm)):
            continue
        surf = SurfaceEstimate(f.left.depth, scene.rig.left, "truth")
        res = intersect_surface(surf, t.tip_mm, t.axis_dir, scene.rig)
        assert res.found
        assert np.linalg.norm(res.point_mm - t.intersection_mm) < 0.05
        if t.intersection_visible["right"]:
            assert np.linalg.norm(res.pixel_right - t.intersection_px["right"]) < 0.2


def test_phantom_intersection_from_stereo(vga_like):
    scene, frames = vga_like
    sd = StereoDepth(scene.rig)
    errs = []
    for f in frames:
        t = f.truth
        res = intersect_surface(sd.compute(f.left.rgb, f.right.rgb), t.tip_mm, t.axis_dir)
        if res.found and np.all(np.isfinite(t.intersection_mm)):
            errs.append(np.linalg.norm(res.point_mm - t.intersection_mm))
    assert len(errs) >= 3 and np.median(errs) < 2.0


def test_misses_are_reported_not_guessed():
    normal, point = np.array([0, 0, -1.0]), np.array([0, 0, 100.0])
    depth = _plane_depth(normal, point)
    tip = np.array([0.0, 0.0, 60.0])
    away = intersect_surface(SurfaceEstimate(depth, CAM, "p"), tip, [0, 0, -1.0])
    assert not away.found and "away" in away.reason and math.isnan(away.point_mm[0])
    holed = depth.copy()
    c = CAM.project(np.array([0, 0, 100.0]))
    holed[int(c[1]) - 6:int(c[1]) + 7, int(c[0]) - 6:int(c[0]) + 7] = 0
    hole = intersect_surface(SurfaceEstimate(holed, CAM, "p"), tip, [0, 0, 1.0])
    assert not hole.found and "hole" in hole.reason
    nan_pose = intersect_surface(SurfaceEstimate(depth, CAM, "p"), [np.nan] * 3, [0, 0, 1.0])
    assert not nan_pose.found


def test_an_occluding_tool_is_not_the_surface():
    """A near object hiding the axis's path in the image (a grasper) must not stop the march."""
    normal, point = np.array([0, 0, -1.0]), np.array([0, 0, 100.0])
    depth = _plane_depth(normal, point)
    tip = np.array([-10.0, 0.0, 60.0])
    axis = np.array([0.3, 0.0, 1.0]) / np.linalg.norm([0.3, 0.0, 1.0])
    # a tool at 40 mm covering the image of the ray's middle part
    mid = CAM.project(tip + 20 * axis)
    tool = depth.copy()
    tool[:, int(mid[0]) - 4:int(mid[0]) + 4] = 40.0
    res = intersect_surface(SurfaceEstimate(tool, CAM, "p"), tip, axis)
    truth = _ray_plane(tip, axis, normal, point)
    assert res.found and np.linalg.norm(res.point_mm - truth) < 0.05


def test_uncertainty_matches_monte_carlo():
    rng = np.random.default_rng(0)
    normal = np.array([0.3, 0.0, -1.0]) / np.linalg.norm([0.3, 0.0, -1.0])
    point = np.array([0, 0, 100.0])
    tip, axis = np.array([0.0, 0.0, 70.0]), np.array([0.0, 0.0, 1.0])
    sigma = PoseUncertainty(tip_mm=0.5, axis_deg=1.0, depth_mm=0.8)
    res = intersect_surface(SurfaceEstimate(_plane_depth(normal, point), CAM, "p"), tip, axis,
                            sigma=sigma)
    hits = []
    for _ in range(4000):
        d_axis = axis + rng.normal(0, math.radians(sigma.axis_deg), 3) * [1, 1, 0]
        d_axis /= np.linalg.norm(d_axis)
        shifted = point + np.array([0, 0, rng.normal(0, sigma.depth_mm)])
        hits.append(_ray_plane(tip + rng.normal(0, sigma.tip_mm, 3), d_axis, normal, shifted))
    mc = float(np.sqrt(np.trace(np.cov(np.array(hits).T))))
    assert res.uncertainty_mm == pytest.approx(mc, rel=0.1)


def test_footprint_of_a_perpendicular_plane_is_the_cone_circle():
    d = 30.0
    depth = _plane_depth([0, 0, -1.0], [0, 0, 60.0 + d])
    fp = collimator_footprint(SurfaceEstimate(depth, CAM, "p"), [0, 0, 60.0], [0, 0, 1.0],
                              fwhm_deg=40.0, n_rays=72)
    r = d * math.tan(math.radians(20.0))
    assert fp is not None
    assert np.allclose(np.linalg.norm(fp.points_mm[:, :2], axis=1), r, atol=0.02)
    assert fp.area_mm2 == pytest.approx(math.pi * r * r, rel=0.01)  # 72-gon vs circle
    (cx, cy), (w, h), _ = fp.ellipse
    assert abs(w - h) / max(w, h) < 0.05


def test_a_sparse_cloud_spread_along_the_axis_is_not_found_and_does_not_crash():
    """Issue 20: six points 3 mm apart along the axis (an SfM cloud with --radius 2.5) raised
    IndexError; a sparse crossing within twice the radius is still found."""
    axis = np.array([0.0, 0.0, 1.0])
    spread = np.array([[0.5, 0.0, 20.0 + 3.0 * k] for k in range(6)])
    res = intersect_point_cloud(spread, np.zeros(3), axis, radius_mm=2.5)
    assert not res.found and "spread along it" in res.reason
    # a plane tilted 45 degrees: the points within 2.5 mm of the axis span 5 mm along it
    u = np.linspace(-2.4, 2.4, 7)
    tilted = np.array([[x, 0.0, 30.0 + x] for x in u])
    res = intersect_point_cloud(tilted, np.zeros(3), axis, radius_mm=2.5)
    assert res.found and abs(res.point_mm[2] - 30.0) < 0.5
