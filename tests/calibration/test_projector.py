"""Projector calibration from Gray-code captures of a board; camera-projector depth from it."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.calibration import CalibrationBoard
from radioguide.calibration.projector import load_projector_calibration
from radioguide.cli.main import app
from radioguide.errors import CalibrationError
from radioguide.geometry import invert_transform, save_camera_calibration
from radioguide.sim import (
    LaparoscopeConfig,
    PoseRanges,
    Renderer,
    Scene,
    SceneConfig,
    random_poses,
)
from radioguide.sim.board import board_view_poses, render_board_patterns
from radioguide.sim.structured_light import projector_model, render_structured_light

BOARD = CalibrationBoard("chessboard", (9, 6), 6.0)


@pytest.fixture(scope="module")
def rig_and_captures(tmp_path_factory):
    root = tmp_path_factory.mktemp("projector")
    scene = Scene(SceneConfig(seed=2, laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    proj, T_cam_proj = projector_model(renderer)
    cam = scene.rig.left
    save_camera_calibration(cam, root / "camera.yaml")
    rng = np.random.default_rng(0)
    poses = board_view_poses(BOARD, cam, 8, rng, distance_mm=(100, 150), max_tilt_deg=30,
                             T_other_cam=invert_transform(T_cam_proj), other=proj)
    rays = cam.pixel_rays()
    for k, T in enumerate(poses):
        folder = root / "captures" / f"pose{k:02d}"
        folder.mkdir(parents=True)
        for name, img in render_board_patterns(BOARD, cam, T, proj, T_cam_proj, rng,
                                               rays=rays).items():
            cv2.imwrite(str(folder / f"{name}.png"), img)
    res = CliRunner().invoke(app, [
        "calibrate", "projector", "--captures", str(root / "captures"), "--calib",
        str(root / "camera.yaml"), "--inner", "9x6", "--square-mm", "6", "--out",
        str(root / "projector.yaml")])
    return root, scene, renderer, proj, T_cam_proj, res


def test_calibrate_projector_recovers_the_projector(rig_and_captures):
    root, _, _, proj, T_cam_proj, res = rig_and_captures
    assert res.exit_code == 0, res.stderr
    assert "8 of 8 poses used" in res.stdout
    est, T_est = load_projector_calibration(root / "projector.yaml")
    assert est.size == proj.size
    assert np.abs(np.diag(est.K)[:2] / np.diag(proj.K)[:2] - 1).max() < 0.005
    assert np.abs(est.K[:2, 2] - proj.K[:2, 2]).max() < 3.0
    assert np.linalg.norm(T_est[:3, 3] - T_cam_proj[:3, 3]) < 0.3
    R = T_est[:3, :3].T @ T_cam_proj[:3, :3]
    assert np.rad2deg(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))) < 0.1


def test_camera_projector_depth_from_the_calibrated_projector(rig_and_captures, tmp_path):
    root, scene, renderer, _, _, res = rig_and_captures
    assert res.exit_code == 0, res.stderr
    # the tissue at the distances the board was calibrated over (100-150 mm)
    pose = random_poses(scene, 1, np.random.default_rng(4),
                        PoseRanges(camera_distance_mm=(60.0, 90.0)))[0]
    capture = render_structured_light(renderer, pose, seed=1)["left"]
    folder = tmp_path / "sl"
    folder.mkdir()
    for name, img in capture.images.items():
        cv2.imwrite(str(folder / f"{name}.png"), img[..., ::-1])
    res = CliRunner().invoke(app, [
        "surface", "--method", "sl", "--left", str(folder), "--calib", str(root / "camera.yaml"),
        "--projector-calib", str(root / "projector.yaml"), "--out", str(tmp_path / "surf")])
    assert res.exit_code == 0, res.stderr
    depth = np.load(tmp_path / "surf" / "depth.npy")
    truth = renderer.render_frame(pose, seed=1).left.depth
    both = (depth > 0) & (truth > 0)
    assert both.mean() > 0.2
    assert 90 < np.median(truth[both]) < 160
    assert np.median(np.abs(depth[both] - truth[both])) < 0.3


def test_projector_file_errors(tmp_path, rig_and_captures):
    root = rig_and_captures[0]
    with pytest.raises(CalibrationError, match="not a projector calibration"):
        load_projector_calibration(root / "camera.yaml")
    res = CliRunner().invoke(app, [
        "calibrate", "projector", "--captures", str(tmp_path), "--calib",
        str(root / "camera.yaml"), "--inner", "9x6", "--square-mm", "6", "--out",
        str(tmp_path / "p.yaml")])
    assert res.exit_code == 2 and "no pose folders" in res.stderr
