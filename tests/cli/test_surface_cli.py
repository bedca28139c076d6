import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app
from radioguide.geometry.stereo import save_stereo_calibration
from radioguide.sim import LaparoscopeConfig, PoseRanges, Renderer, Scene, SceneConfig, random_poses

runner = CliRunner()


@pytest.fixture(scope="module")
def stereo_files(tmp_path_factory):
    scene = Scene(SceneConfig(seed=5, laparoscope=LaparoscopeConfig(width=640, height=512)))
    pose = random_poses(scene, 1, np.random.default_rng(8),
                        PoseRanges(camera_distance_mm=(80.0, 100.0)))[0]
    frame = Renderer(scene).render_frame(pose, seed=0)
    root = tmp_path_factory.mktemp("stereo")
    cv2.imwrite(str(root / "left.png"), frame.left.rgb[..., ::-1])
    cv2.imwrite(str(root / "right.png"), frame.right.rgb[..., ::-1])
    save_stereo_calibration(scene.rig, root / "rig.yaml")
    good = {"frame": 0, "time_s": 0.0, "detected": True,
            "T_cam_probe": frame.truth.T_cam_probe.tolist()}
    lost = {"frame": 1, "time_s": 0.04, "detected": False,
            "T_cam_probe": np.full((4, 4), None).tolist()}
    (root / "poses.jsonl").write_text(json.dumps(good) + "\n" + json.dumps(lost) + "\n")
    return root, frame


@pytest.mark.parametrize("args", [["surface", "--help"], ["sensing", "intersect", "--help"]])
def test_help(args):
    res = runner.invoke(app, args)
    assert res.exit_code == 0 and "Usage" in res.stdout


def test_surface_then_sensing(stereo_files):
    root, frame = stereo_files
    res = runner.invoke(app, ["surface", "--left", str(root / "left.png"), "--right",
                              str(root / "right.png"), "--calib", str(root / "rig.yaml"),
                              "--out", str(root / "surf")])
    assert res.exit_code == 0, res.stderr
    depth = np.load(root / "surf" / "depth.npy")
    tissue = (frame.left.part == 1) & (depth > 0)
    assert np.median(np.abs(depth[tissue] - frame.left.depth[tissue])) < 1.0
    assert (root / "surf" / "cloud.ply").stat().st_size > 1000
    assert (root / "surf" / "preview.png").exists()
    res = runner.invoke(app, ["sensing", "intersect", "--poses", str(root / "poses.jsonl"),
                              "--surface", str(root / "surf"), "--calib", str(root / "rig.yaml"),
                              "--out", str(root / "sensing.jsonl")])
    assert res.exit_code == 0, res.stderr
    rows = [json.loads(x) for x in (root / "sensing.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and rows[0]["found"] and not rows[1]["found"]
    err = np.linalg.norm(np.array(rows[0]["point_mm"]) - frame.truth.intersection_mm)
    assert err < 2.0
    assert rows[0]["footprint"]["area_mm2"] > 0 and rows[1]["reason"] == "probe not detected"


@pytest.mark.parametrize("case, message", [
    ("size", "left.png is 640x512 but"),
    ("no_right", "needs --right"),
    ("calib", "malformed calibration"),
    ("surface", "not a surface folder"),
])
def test_bad_input_is_one_line_and_exit_2(stereo_files, tmp_path, case, message):
    root, _ = stereo_files
    calib = str(root / "rig.yaml")
    if case == "size":
        small = cv2.resize(cv2.imread(str(root / "right.png")), (320, 256))
        cv2.imwrite(str(tmp_path / "r.png"), small)
        args = ["surface", "--left", str(root / "left.png"), "--right", str(tmp_path / "r.png"),
                "--calib", calib, "--out", str(tmp_path / "o")]
    elif case == "no_right":
        args = ["surface", "--left", str(root / "left.png"), "--calib", calib,
                "--out", str(tmp_path / "o")]
    elif case == "calib":
        (tmp_path / "bad.yaml").write_text("%YAML:1.0\n---\nM1: 1\n")
        args = ["surface", "--left", str(root / "left.png"), "--right", str(root / "right.png"),
                "--calib", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "o")]
    else:
        args = ["sensing", "intersect", "--poses", str(root / "poses.jsonl"), "--surface",
                str(tmp_path),
                "--out", str(tmp_path / "s.jsonl")]
    res = runner.invoke(app, args)
    assert res.exit_code == 2
    assert message in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
