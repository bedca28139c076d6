import cv2
import numpy as np
import pytest

from radioguide.errors import CalibrationError
from radioguide.geometry import PinholeCamera, load_stereo_calibration, save_stereo_calibration
from radioguide.sim import LaparoscopeConfig
from tests.conftest import DATA


def test_scared_calibration_loads():
    path = DATA / "scared_endoscope_calibration.yaml"
    rig = load_stereo_calibration(path, image_size=(1280, 1024))
    assert rig.left.K[0, 0] == pytest.approx(1035.1803437283436)
    assert rig.right.K[0, 2] == pytest.approx(688.45693286478010)
    assert rig.baseline_mm == pytest.approx(4.3537, abs=1e-3)
    assert rig.left.size == (1280, 1024)


def test_scared_calibration_needs_a_size():
    with pytest.raises(CalibrationError, match="image size"):
        load_stereo_calibration(DATA / "scared_endoscope_calibration.yaml")


def test_round_trip(tmp_path):
    rig = LaparoscopeConfig(width=640, height=512, baseline_mm=4.5, toe_in_deg=0.4,
                            distortion=(-0.1, 0.02, 0.0, 0.0, 0.0)).rig()
    save_stereo_calibration(rig, tmp_path / "rig.yaml")
    back = load_stereo_calibration(tmp_path / "rig.yaml")
    np.testing.assert_allclose(back.left.K, rig.left.K)
    np.testing.assert_allclose(back.right.dist, rig.right.dist)
    np.testing.assert_allclose(back.T_right_left, rig.T_right_left, atol=1e-12)
    assert back.left.size == (640, 512)


def test_missing_key_and_garbage(tmp_path):
    fs = cv2.FileStorage(str(tmp_path / "bad.yaml"), cv2.FILE_STORAGE_WRITE)
    fs.write("M1", np.eye(3))
    fs.release()
    with pytest.raises(CalibrationError, match="'D1' is missing"):
        load_stereo_calibration(tmp_path / "bad.yaml", image_size=(64, 64))
    (tmp_path / "junk.yaml").write_text("this is : not [ opencv")
    with pytest.raises(CalibrationError):
        load_stereo_calibration(tmp_path / "junk.yaml", image_size=(64, 64))
    with pytest.raises(CalibrationError, match="not found"):
        load_stereo_calibration(tmp_path / "absent.yaml")


def test_rectification_makes_rows_agree():
    rig = LaparoscopeConfig(width=640, height=512, toe_in_deg=1.0).rig()
    rect = rig.rectify()
    p_left = np.array([[4.0, -3.0, 90.0], [-12.0, 9.0, 60.0]])
    p_right = p_left @ rig.R.T + rig.T
    a = cv2.projectPoints(p_left @ rect.R1.T, np.zeros(3), np.zeros(3), rect.P1[:, :3], None)[0]
    b = cv2.projectPoints(p_right @ rect.R2.T, np.zeros(3), np.zeros(3), rect.P2[:, :3], None)[0]
    np.testing.assert_allclose(a[:, 0, 1], b[:, 0, 1], atol=1e-6)
    assert rect.baseline_mm == pytest.approx(rig.baseline_mm, rel=1e-9)


def test_one_camera_file_round_trips_and_a_stereo_reader_says_what_it_lacks(tmp_path):
    from radioguide.geometry.stereo import (
        is_stereo_calibration,
        load_camera_calibration,
        save_camera_calibration,
    )

    cam = PinholeCamera(K=np.array([[800.0, 0, 330], [0, 805, 250], [0, 0, 1]]), width=640,
                        height=512, dist=[-0.3, 0.1, 0.001, -0.002, 0.01])
    save_camera_calibration(cam, tmp_path / "mono.yaml", extra={"rms_px": 0.21})
    back = load_camera_calibration(tmp_path / "mono.yaml")
    np.testing.assert_array_equal(back.K, cam.K)
    np.testing.assert_array_equal(back.dist, cam.dist)
    assert back.size == (640, 512) and not is_stereo_calibration(tmp_path / "mono.yaml")
    fs = cv2.FileStorage(str(tmp_path / "mono.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.getNode("rms_px").real() == pytest.approx(0.21)
    fs.release()
    with pytest.raises(CalibrationError, match="one-camera calibration"):
        load_stereo_calibration(tmp_path / "mono.yaml")
    rig = LaparoscopeConfig(width=640, height=512).rig()
    save_stereo_calibration(rig, tmp_path / "rig.yaml")
    assert is_stereo_calibration(tmp_path / "rig.yaml")
    np.testing.assert_allclose(load_camera_calibration(tmp_path / "rig.yaml").K, rig.left.K)
    far = PinholeCamera(K=np.array([[800.0, 0, 900], [0, 805, 250], [0, 0, 1]]), width=640,
                        height=512)
    save_camera_calibration(far, tmp_path / "off.yaml")
    with pytest.raises(CalibrationError, match="principal point"):
        load_camera_calibration(tmp_path / "off.yaml")
