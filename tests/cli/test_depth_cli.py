import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app

runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("depth_cli")
    cfg = root / "cfg.yaml"
    cfg.write_text(f"method: m3depth\ndata: {{kind: phantom, frames: 4, seed: 2}}\nheight: 64\n"
                   f"width: 96\nbatch_size: 2\nepochs: 1\nlr: 0.001\nout: {root / 'run'}\n")
    result = runner.invoke(app, ["depth", "train", "--config", str(cfg)])
    assert result.exit_code == 0, result.output
    assert "2 steps" in result.output
    return root, cfg, root / "run" / "last.pt"


def test_eval_prints_the_thesis_table(trained):
    root, cfg, ck = trained
    out = root / "table.md"
    result = runner.invoke(app, ["depth", "eval", "--checkpoint", str(ck), "--config", str(cfg),
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert "| m3depth (run) | yes | yes |" in text and "SGBM (OpenCV)" in text
    assert "reconstruction SSIM" in text


def test_predict_and_export(trained, tmp_path):
    root, _, ck = trained
    img = np.random.default_rng(0).integers(0, 255, (80, 120, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "l.png"), img)
    result = runner.invoke(app, ["depth", "predict", "--checkpoint", str(ck), "--left",
                                 str(tmp_path / "l.png"), "--out", str(tmp_path / "pred"),
                                 "--focal-px", "90", "--baseline-mm", "5"])
    assert result.exit_code == 0, result.output
    depth = np.load(tmp_path / "pred" / "depth" / "l.npy")
    assert depth.shape == (80, 120) and np.isfinite(depth).all()
    assert (tmp_path / "pred" / "preview" / "l.png").is_file()
    result = runner.invoke(app, ["depth", "export", "--checkpoint", str(ck), "--out",
                                 str(tmp_path / "m.onnx"), "--focal-px", "70",
                                 "--baseline-mm", "5"])
    assert result.exit_code == 0, result.output
    rel = float(result.output.split("difference")[1].split()[0])
    assert rel < 1e-4 and (tmp_path / "m.onnx").is_file()


def _fails_cleanly(args, message):
    result = runner.invoke(app, ["depth", *args])
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output


def test_missing_calibration_and_corrupt_checkpoint_are_clear_errors(trained, tmp_path):
    _, _, ck = trained
    cv2.imwrite(str(tmp_path / "l.png"), np.zeros((64, 96, 3), np.uint8))
    _fails_cleanly(["predict", "--checkpoint", str(ck), "--left", str(tmp_path / "l.png"),
                    "--out", str(tmp_path / "o")], "needs the rig")
    (tmp_path / "bad.pt").write_bytes(b"junk")
    _fails_cleanly(["export", "--checkpoint", str(tmp_path / "bad.pt"), "--out",
                    str(tmp_path / "m.onnx"), "--focal-px", "1", "--baseline-mm", "1"],
                   "cannot read checkpoint")


def test_train_rejects_a_bad_config(tmp_path):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("method: m3depth\nlearning_rate: 1\n")
    result = runner.invoke(app, ["depth", "train", "--config", str(cfg)])
    assert result.exit_code == 2 and "learning_rate" in result.output
