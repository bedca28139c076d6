"""Camera calibration on phantom renders of a board at known intrinsics, distortion and baseline."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.calibration import (
    CalibrationBoard,
    ScreenSettings,
    calibrate_mono,
    calibrate_stereo,
    edge_blur_px,
    screen_views,
)
from radioguide.cli.main import app
from radioguide.errors import CalibrationError
from radioguide.geometry import (
    PinholeCamera,
    StereoRig,
    axis_angle_to_matrix,
    load_camera_calibration,
    load_stereo_calibration,
    make_transform,
)
from radioguide.sim.board import (
    BoardView,
    board_corner_truth,
    board_view_poses,
    render_board_view,
)
from tests.browser import chromium

W, H = 640, 480
LEFT = PinholeCamera(K=np.array([[520.0, 0, 318.5], [0, 522.0, 243.0], [0, 0, 1]]), width=W,
                     height=H, dist=[-0.25, 0.09, 0.001, -0.0005, -0.015])
RIGHT = PinholeCamera(K=np.array([[516.0, 0, 325.0], [0, 517.5, 238.0], [0, 0, 1]]), width=W,
                      height=H, dist=[-0.24, 0.08, -0.0008, 0.0004, -0.01])
RIG = StereoRig(LEFT, RIGHT, axis_angle_to_matrix([0.004, -0.01, 0.003]),
                np.array([-5.2, 0.05, 0.1]))
CHESS = CalibrationBoard("chessboard", (9, 6), 5.0)
CHARUCO = CalibrationBoard("charuco", (9, 6), 5.0)


def _grey(rgb):
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


@pytest.fixture(scope="module")
def rays():
    return LEFT.scaled(2).pixel_rays(), RIGHT.scaled(2).pixel_rays()


@pytest.fixture(scope="module")
def stereo_folders(tmp_path_factory, rays):
    """14 pairs of a 9x6 chessboard, then a blurred pair and a repeat of pair 01."""
    root = tmp_path_factory.mktemp("board_views")
    rng = np.random.default_rng(7)
    poses = board_view_poses(CHESS, LEFT, 14, rng, distance_mm=(60, 130),
                             T_other_cam=RIG.T_right_left, other=RIGHT)
    for side in ("left", "right"):
        (root / side).mkdir()
    for i, T in enumerate(poses):
        for side, cam, T_cam, r in (("left", LEFT, T, rays[0]),
                                    ("right", RIGHT, RIG.T_right_left @ T, rays[1])):
            img = render_board_view(CHESS, cam, T_cam, rng, rays=r)
            cv2.imwrite(str(root / side / f"view{i:02d}.png"), img[..., ::-1])
            if i == 0:
                blurred = render_board_view(CHESS, cam, T_cam, rng, BoardView(blur_sigma_px=3.0),
                                            rays=r)
                cv2.imwrite(str(root / side / "view90_blurred.png"), blurred[..., ::-1])
            if i == 1:
                cv2.imwrite(str(root / side / "view91_repeat.png"), img[..., ::-1])
    return root


def _check_camera(est: PinholeCamera, truth: PinholeCamera) -> None:
    f_err = np.abs(np.diag(est.K)[:2] / np.diag(truth.K)[:2] - 1)
    c_err = np.abs(est.K[:2, 2] - truth.K[:2, 2])
    assert f_err.max() < 0.005, f_err  # focal length within 0.5 %
    assert c_err.max() < 2.0, c_err  # principal point within 2 px
    # the whole lens model, 10 % in from the image's corners (views reach there): a ray of the
    # true camera lands within a pixel of where the estimate puts it
    corner = np.array([[0.1, 0.1], [0.9, 0.1], [0.1, 0.9], [0.9, 0.9]]) * [W, H]
    ideal = truth.undistort_pixels(corner)
    np.testing.assert_allclose(est.distort_normalized(ideal) @ est.K[:2, :2].T + est.K[:2, 2],
                               corner, atol=1.0)


def test_stereo_calibration_from_the_cli_recovers_the_rig(stereo_folders, tmp_path):
    out = tmp_path / "cal"
    res = CliRunner().invoke(app, [
        "calibrate", "camera", "--left", str(stereo_folders / "left"), "--right",
        str(stereo_folders / "right"), "--board", "chessboard", "--inner", "9x6", "--square-mm",
        "5", "--out", str(out)])
    assert res.exit_code == 0, res.stderr
    rig = load_stereo_calibration(out / "calibration.yaml")
    _check_camera(rig.left, LEFT)
    _check_camera(rig.right, RIGHT)
    assert rig.baseline_mm == pytest.approx(RIG.baseline_mm, rel=0.01)
    angle = np.rad2deg(np.arccos(np.clip((np.trace(rig.R @ RIG.R.T) - 1) / 2, -1, 1)))
    assert angle < 0.2
    fs = cv2.FileStorage(str(out / "calibration.yaml"), cv2.FILE_STORAGE_READ)
    rms = fs.getNode("rms_px").real()
    pairs = int(fs.getNode("pairs_used").real())
    fs.release()
    assert 0 < rms < 0.3 and pairs == 14  # the blurred pair and the repeat are not used
    m = re.search(r"(\d+) of 16 views used, RMS ([0-9.]+) px, baseline ([0-9.]+) mm", res.stdout)
    assert m and int(m.group(1)) == 14 and float(m.group(3)) == pytest.approx(5.2, rel=0.01)
    page = (out / "report.html").read_text()
    assert "view90_blurred" in page and "blurred (edges" in page
    assert "view91_repeat" in page and "near-duplicate of view01" in page


def test_one_camera_calibration_writes_a_file_track_accepts(stereo_folders, tmp_path):
    out = tmp_path / "mono"
    res = CliRunner().invoke(app, [
        "calibrate", "camera", "--left", str(stereo_folders / "left"), "--inner", "9x6",
        "--square-mm", "5", "--out", str(out)])
    assert res.exit_code == 0, res.stderr
    cam = load_camera_calibration(out / "calibration.yaml")
    _check_camera(cam, LEFT)
    with pytest.raises(CalibrationError, match="one-camera"):
        load_stereo_calibration(out / "calibration.yaml")


def test_charuco_partial_views_and_the_library_path(rays):
    """A ChArUco board half out of the image is still a view; corners land on the truth."""
    rng = np.random.default_rng(3)
    poses = board_view_poses(CHARUCO, LEFT, 10, rng, distance_mm=(60, 130))
    shift = make_transform(np.eye(3), [40.0, 0.0, 0.0])  # the board slid right: part outside
    images, truths = [], []
    for i, T in enumerate([*poses, shift @ poses[0], shift @ poses[3]]):
        images.append((f"v{i}", _grey(render_board_view(CHARUCO, LEFT, T, rng, rays=rays[0]))))
        truths.append(board_corner_truth(CHARUCO, LEFT, T))
    views = screen_views(CHARUCO, images)
    for view, truth in zip(views, truths, strict=True):
        assert view.detection is not None
        err = np.linalg.norm(view.detection.corners_px - truth[view.detection.ids], axis=1)
        assert np.median(err) < 0.15 and err.max() < 0.6
    partial = [v for v in views[-2:] if len(v.detection.ids) < CHARUCO.n_corners]
    assert partial, "the slid boards should show only part of their corners"
    cal = calibrate_mono(CHARUCO, views, (W, H))
    _check_camera(cal.camera, LEFT)
    assert cal.rms_px < 0.3


def test_edge_blur_follows_a_known_gaussian(rays):
    rng = np.random.default_rng(5)
    T = board_view_poses(CHESS, LEFT, 1, rng, distance_mm=(90, 100), max_tilt_deg=10)[0]
    sharp = _grey(render_board_view(CHESS, LEFT, T, rng, BoardView(noise_sigma=0.5),
                                    rays=rays[0]))
    det = CHESS.detect(sharp)
    base = edge_blur_px(sharp, CHESS, det)
    assert 0.2 < base < 1.0
    for sigma in (1.5, 2.5):
        blurred = cv2.GaussianBlur(sharp, (0, 0), sigma)
        expected = np.hypot(base, sigma)
        assert edge_blur_px(blurred, CHESS, det) == pytest.approx(expected, rel=0.2)


def test_a_chessboard_turned_over_is_numbered_from_its_black_corner(rays):
    rng = np.random.default_rng(11)
    T = board_view_poses(CHESS, LEFT, 1, rng, distance_mm=(90, 110), max_tilt_deg=15)[0]
    centre = np.array([5.0, 3.5, 0.0]) * CHESS.square_mm
    turn = make_transform(axis_angle_to_matrix([0, 0, np.pi]), centre + centre)  # about centre
    for pose in (T, T @ turn):
        det = CHESS.detect(_grey(render_board_view(CHESS, LEFT, pose, rng, rays=rays[0])))
        truth = board_corner_truth(CHESS, LEFT, pose)
        assert np.linalg.norm(det.corners_px - truth, axis=1).max() < 0.6


def test_stereo_refuses_a_board_that_looks_the_same_turned_over():
    board = CalibrationBoard("chessboard", (8, 6), 10.0)
    with pytest.raises(CalibrationError, match="looks the same turned over"):
        calibrate_stereo(board, [], [], (W, H))


def test_too_few_views_wrong_board_and_mixed_sizes_exit_2(stereo_folders, tmp_path):
    few = tmp_path / "few"
    few.mkdir()
    for name in ("view00", "view01", "view02", "view90_blurred"):
        (few / f"{name}.png").write_bytes((stereo_folders / "left" / f"{name}.png").read_bytes())
    runner = CliRunner()
    base = ["calibrate", "camera", "--square-mm", "5", "--out", str(tmp_path / "o")]
    res = runner.invoke(app, [*base, "--left", str(few), "--inner", "9x6"])
    assert res.exit_code == 2
    assert "3 usable views of 4, at least 6 needed (1 blurred)" in res.stderr
    res = runner.invoke(app, [*base, "--left", str(few), "--inner", "8x5"])
    assert res.exit_code == 2 and "found in none of the 4 views" in res.stderr
    img = cv2.imread(str(few / "view00.png"))
    cv2.imwrite(str(few / "view50.png"), cv2.resize(img, (320, 240)))
    res = runner.invoke(app, [*base, "--left", str(few), "--inner", "9x6"])
    assert res.exit_code == 2 and "differs from 640x480" in res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "o").exists()


def test_screening_thresholds_are_the_callers():
    settings = ScreenSettings(max_blur_px=0.1)
    rng = np.random.default_rng(2)
    T = board_view_poses(CHESS, LEFT, 1, rng)[0]
    img = _grey(render_board_view(CHESS, LEFT, T, rng))
    (view,) = screen_views(CHESS, [("a", img)], settings)
    assert view.rejected.startswith("blurred")


def test_board_print_is_at_scale_and_detectable(tmp_path):
    out = tmp_path / "board"
    res = CliRunner().invoke(app, ["calibrate", "board", "--kind", "chessboard", "--inner",
                                   "9x6", "--square-mm", "12", "--dpi", "300", "--out", str(out)])
    assert res.exit_code == 0, res.stderr
    svg = (out / "board.svg").read_text()
    assert 'width="144.000mm"' in svg  # 10 squares and a square of margin on each side
    png = cv2.imread(str(out / "board.png"), cv2.IMREAD_GRAYSCALE)
    px_per_mm = 300 / 25.4
    assert png.shape[1] == round(12 * 12 * px_per_mm)
    strip = png[round(12 * 9 * px_per_mm):]  # under the board (7 rows and the margins)
    bar = np.nonzero(strip[strip.shape[0] // 3] < 128)[0]  # the 10 mm scale bar
    assert bar.max() - bar.min() + 1 == pytest.approx(10 * px_per_mm, abs=2)
    data = (out / "board.png").read_bytes()
    ppm = int.from_bytes(data[data.index(b"pHYs") + 4:][:4], "big")
    assert ppm == round(300 / 25.4 * 1000)
    det = CHESS.detect(cv2.resize(png, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA))
    assert det is not None
    step = np.linalg.norm(np.diff(det.corners_px[:9], axis=0), axis=1)
    np.testing.assert_allclose(step, 12 * px_per_mm * 0.5, rtol=0.01)
    res = CliRunner().invoke(app, ["calibrate", "board", "--kind", "charuco", "--out",
                                   str(tmp_path / "ch")])
    assert res.exit_code == 0, res.stderr
    png = cv2.imread(str(tmp_path / "ch" / "board.png"), cv2.IMREAD_GRAYSCALE)
    det = CalibrationBoard("charuco", (9, 6), 12.0).detect(
        cv2.resize(png, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA))
    assert det is not None and len(det.ids) == 54


def test_the_report_reads_in_a_browser(stereo_folders, tmp_path):
    out = tmp_path / "cal"
    res = CliRunner().invoke(app, [
        "calibrate", "camera", "--left", str(stereo_folders / "left"), "--right",
        str(stereo_folders / "right"), "--inner", "9x6", "--square-mm", "5", "--out", str(out)])
    assert res.exit_code == 0, res.stderr
    dom = chromium(tmp_path, (out / "report.html").as_uri(), "--dump-dom").stdout
    rows = dict(re.findall(r"<tr><td>([^<]+)</td><td>([^<]+)</td></tr>", dom))
    assert rows["left views used"] == "14 of 16" and rows["stereo pairs used"] == "14"
    assert float(rows["baseline"].split()[0]) == pytest.approx(5.2, rel=0.01)
    assert float(rows["rectified row error"].split()[1]) < 0.3
    assert re.search(r"id=\"verdict\">(good|improve)", dom)
    assert dom.count("<img src=\"data:image/png;base64,") == 3  # errors, coverage, pair
    shot = tmp_path / "report.png"
    chromium(tmp_path, (out / "report.html").as_uri(), f"--screenshot={shot}")
    assert cv2.imread(str(shot)).std() > 20


def test_the_docs_walkthrough_sim_board_views_then_calibrate(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["sim", "board-views", "--out", str(tmp_path / "bv"), "--views",
                              "8", "--no-stereo", "--width", "640", "--height", "480",
                              "--board", "charuco", "--inner", "5x4", "--square-mm", "4"])
    assert res.exit_code == 0, res.stderr
    assert not (tmp_path / "bv" / "right").exists()
    res = runner.invoke(app, ["calibrate", "camera", "--left", str(tmp_path / "bv" / "left"),
                              "--board", "charuco", "--inner", "5x4", "--square-mm", "4",
                              "--out", str(tmp_path / "cal")])
    assert res.exit_code == 0, res.stderr
    assert "8 of 11 views used" in res.stdout  # two blurred, one repeat
    truth = load_camera_calibration(tmp_path / "bv" / "truth.yaml")
    est = load_camera_calibration(tmp_path / "cal" / "calibration.yaml")
    assert np.abs(np.diag(est.K)[:2] / np.diag(truth.K)[:2] - 1).max() < 0.005
    assert np.abs(est.K[:2, 2] - truth.K[:2, 2]).max() < 2.0
