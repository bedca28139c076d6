import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.surface import SurfaceEstimate, depth_accuracy, load_surface


def _plane(cam: PinholeCamera, z0: float = 100.0) -> np.ndarray:
    return np.full((cam.height, cam.width), z0, np.float32)


def test_points_are_backprojected_pixels():
    cam = PinholeCamera.from_fov(64, 48, 70.0, dist=[0.05, -0.01, 0, 0, 0])
    depth = _plane(cam)
    depth[:5] = 0  # unknown rows
    s = SurfaceEstimate(depth, cam, "test")
    pts = s.points()
    assert len(pts) == 43 * 64 and np.allclose(pts[:, 2], 100.0)
    # reprojecting the cloud lands on the pixel centres it came from
    v, u = np.nonzero(s.valid)
    assert np.allclose(cam.project(pts), np.column_stack([u, v]), atol=1e-6)


def test_save_load_roundtrip_and_ply(tmp_path):
    cam = PinholeCamera.from_fov(32, 24, 60.0)
    depth = _plane(cam) + np.arange(32, dtype=np.float32)[None]
    depth[0, 0] = np.nan  # non-finite input becomes unknown
    s = SurfaceEstimate(depth, cam, "stereo")
    s.save(tmp_path / "surf", np.zeros((24, 32, 3), np.uint8))
    back = load_surface(tmp_path / "surf")
    assert back.method == "stereo" and np.array_equal(back.depth, s.depth)
    assert np.allclose(back.camera.K, cam.K) and back.depth[0, 0] == 0
    raw = (tmp_path / "surf" / "cloud.ply").read_bytes()
    header, body = raw.split(b"end_header\n", 1)
    n = int(header.split(b"element vertex ")[1].split(b"\n")[0])
    assert n == 32 * 24 - 1 and len(body) == n * (12 + 3)
    xyz = np.frombuffer(body, dtype=[("p", "<f4", 3), ("c", "u1", 3)])["p"]
    assert np.allclose(xyz, s.points(), atol=1e-3)


def test_bad_surface_inputs(tmp_path):
    cam = PinholeCamera.from_fov(32, 24, 60.0)
    with pytest.raises(DataError, match="depth map is"):
        SurfaceEstimate(np.ones((10, 10), np.float32), cam, "x")
    with pytest.raises(DataError, match="not a surface folder"):
        load_surface(tmp_path)


def test_depth_accuracy_against_known_offsets():
    cam = PinholeCamera.from_fov(40, 30, 60.0)
    truth = _plane(cam)
    est = truth.copy()
    est[:, :20] += 1.0  # half the pixels 1 mm off
    est[:, 20:] += 3.0
    est[:3] = 0  # 10 % unknown
    acc = depth_accuracy(SurfaceEstimate(est, cam, "x"), truth)
    assert acc.median_mm == pytest.approx(2.0, abs=1e-4)  # median of equal halves of 1 and 3
    assert acc.p90_mm == pytest.approx(3.0, abs=1e-4)
    assert acc.coverage == pytest.approx(0.9) and acc.n_pixels == 27 * 40
