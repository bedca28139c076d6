import cv2
import numpy as np
import pytest

from radioguide.errors import CalibrationError
from radioguide.geometry import PinholeCamera

DIST = np.array([-0.21, 0.08, 0.0007, -0.0004, -0.012])


def test_project_matches_opencv():
    cam = PinholeCamera.from_fov(1280, 1024, 70.0, dist=DIST)
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-30, 30, 200), rng.uniform(-25, 25, 200),
                           rng.uniform(40, 200, 200)])
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    np.testing.assert_allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-9)


def test_pixel_rays_reproject_to_pixel_centres():
    cam = PinholeCamera.from_fov(160, 128, 70.0, dist=DIST)
    rays = cam.pixel_rays()
    px = cam.project(rays.reshape(-1, 3) * 57.0).reshape(128, 160, 2)
    u, v = np.meshgrid(np.arange(160), np.arange(128))
    assert np.abs(px[..., 0] - u).max() < 1e-6
    assert np.abs(px[..., 1] - v).max() < 1e-6


def test_backproject_inverts_project():
    cam = PinholeCamera.from_fov(640, 512, 60.0, dist=DIST)
    pts = np.array([[3.0, -4.0, 80.0], [-10.0, 8.0, 120.0]])
    back = cam.backproject(cam.project(pts), pts[:, 2])
    np.testing.assert_allclose(back, pts, atol=1e-6)


def test_scaled_keeps_pixel_centres_consistent():
    cam = PinholeCamera.from_fov(1280, 1024, 70.0)
    half = cam.scaled(0.5)
    p = np.array([[5.0, 2.0, 100.0]])
    # a point's pixel at half size equals (pixel + 0.5) / 2 - 0.5 at full size
    np.testing.assert_allclose(half.project(p), (cam.project(p) + 0.5) / 2 - 0.5, atol=1e-9)


def test_points_behind_camera_are_nan():
    cam = PinholeCamera.from_fov(64, 64, 60.0)
    assert np.isnan(cam.project(np.array([0.0, 0.0, -5.0]))).all()


@pytest.mark.parametrize("bad", [dict(width=0), dict(K=np.eye(2))])
def test_bad_intrinsics_raise(bad):
    args = dict(K=np.eye(3) * [[100], [100], [1]], width=64, height=64) | bad
    with pytest.raises(CalibrationError):
        PinholeCamera(**args)
