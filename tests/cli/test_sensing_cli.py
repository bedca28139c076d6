"""``radioguide sensing train|eval|predict`` on a small phantom Coffbee export."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app

runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from radioguide.sim.dataset import DatasetRequest, write_dataset
    from tests.conftest import small_config

    root = tmp_path_factory.mktemp("sensing_cli")
    data = root / "coffbee"
    write_dataset(DatasetRequest("coffbee", 24, seed=4, stage_steps=2,
                                 scene=small_config(4, width=160, height=128)), data)
    checkpoints = {}
    for name, method, extra in (("reg", "sensing", "model: {backbone: resnet18}\n"),
                                ("spot", "unet", "model: {base_channels: 8}\n")):
        kind = "jerry" if method == "sensing" else "jerry_spot"
        stereo = "true" if method == "sensing" else "false"
        cfg = root / f"{name}.yaml"
        cfg.write_text(f"method: {method}\n{extra}data: {{kind: {kind}, path: {data}, "
                       f"stereo: {stereo}}}\nheight: 64\nwidth: 64\nbatch_size: 4\n"
                       f"max_steps: 3\nlr: 0.001\nout: {root / name}\n")
        result = runner.invoke(app, ["sensing", "train", "--config", str(cfg)])
        assert result.exit_code == 0, result.output
        checkpoints[name] = root / name / "last.pt"
    return data, checkpoints


def test_eval_table(trained, tmp_path):
    data, ck = trained
    result = runner.invoke(app, ["sensing", "eval", "--checkpoint", str(ck["reg"]),
                                 "--checkpoint", str(ck["spot"]), "--data", str(data),
                                 "--out", str(tmp_path / "t.md")])
    assert result.exit_code == 0, result.output
    text = (tmp_path / "t.md").read_text()
    for label in ("resnet18+mlp stereo (reg)", "U-Net spot segmentation (spot)",
                  "mean training label", "Failure rate", "3D Mean E."):
        assert label in text


def test_predict_matches_the_evaluation_path(trained, tmp_path):
    from radioguide.learn.checkpoint import load_model
    from radioguide.sensing.evaluate import predict_points
    from radioguide.sensing.jerry import JerryDataset

    data, ck = trained
    out = tmp_path / "p"
    result = runner.invoke(app, ["sensing", "predict", "--checkpoint", str(ck["reg"]),
                                 "--images", str(data / "camera0" / "rgb"), "--right",
                                 str(data / "camera1" / "rgb"), "--axis",
                                 str(data / "line_annotation_sample"), "--out", str(out),
                                 "--overlay"])
    assert result.exit_code == 0, result.output
    ds = JerryDataset(data, "all", (64, 64), stereo=True)
    expected, _ = predict_points(load_model(ck["reg"]), ds)
    got = {}
    for line in (out / "points.txt").read_text().splitlines():
        name, x, y = (s.strip() for s in line.split(","))
        got[name[:-4]] = (float(x), float(y))
    # read_frames names video/folder frames by index; the export's ids are the same numbers
    for frame, exp in zip(ds.frames, expected, strict=True):
        assert np.allclose(got[frame.frame_id], exp, atol=0.05)
    assert len(list((out / "overlay").glob("*.png"))) == len(got)
    rec = [json.loads(x) for x in (out / "points.jsonl").read_text().splitlines()]
    assert all(r["axis_source"] == "file" for r in rec)


def test_predict_finds_the_axis_itself_and_spot_model_needs_no_axis(trained, tmp_path):
    data, ck = trained
    image = str(data / "camera0" / "rgb" / "00000.jpg")
    result = runner.invoke(app, ["sensing", "predict", "--checkpoint", str(ck["spot"]),
                                 "--images", image, "--out", str(tmp_path / "s")])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["sensing", "predict", "--checkpoint", str(ck["reg"]),
                                 "--images", image, "--right",
                                 str(data / "camera1" / "rgb" / "00000.jpg"),
                                 "--out", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    rec = json.loads((tmp_path / "r" / "points.jsonl").read_text())
    assert rec["axis_source"] == "dark_probe"


def test_bad_input(trained, tmp_path):
    data, ck = trained
    result = runner.invoke(app, ["sensing", "predict", "--checkpoint", str(ck["reg"]),
                                 "--images", str(data / "camera0" / "rgb"), "--out",
                                 str(tmp_path / "x")])
    assert result.exit_code == 2 and "stereo" in result.output
    from radioguide.depth import M3Depth
    from radioguide.learn import save_checkpoint

    save_checkpoint(tmp_path / "depth.pt", M3Depth())
    result = runner.invoke(app, ["sensing", "eval", "--checkpoint", str(tmp_path / "depth.pt"),
                                 "--data", str(data)])
    assert result.exit_code == 2 and "not a sensing-area detector" in result.output
    result = runner.invoke(app, ["sensing", "eval", "--checkpoint", str(ck["reg"]),
                                 "--data", str(tmp_path / "nowhere")])
    assert result.exit_code == 2 and "not found" in result.output


def test_predict_with_the_calibration_uses_the_silhouette_axis(trained, tmp_path):
    data, ck = trained
    image = str(data / "camera0" / "rgb" / "00000.jpg")
    args = ["sensing", "predict", "--checkpoint", str(ck["reg"]), "--images", image, "--right",
            str(data / "camera1" / "rgb" / "00000.jpg"), "--calib",
            str(data / "calibration.yaml")]
    result = runner.invoke(app, [*args, "--out", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    rec = json.loads((tmp_path / "r" / "points.jsonl").read_text())
    assert rec["axis_source"] == "silhouette"
    from radioguide.geometry.stereo import load_stereo_calibration

    rig = load_stereo_calibration(data / "calibration.yaml")
    small = tmp_path / "small.png"
    import cv2

    cv2.imwrite(str(small), cv2.imread(image)[: rig.left.height // 2])
    result = runner.invoke(app, ["sensing", "predict", "--checkpoint", str(ck["reg"]),
                                 "--images", str(small), "--calib",
                                 str(data / "calibration.yaml"), "--out", str(tmp_path / "x")])
    assert result.exit_code == 2 and "is for" in result.output
