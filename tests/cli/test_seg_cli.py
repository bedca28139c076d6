import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app

runner = CliRunner()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("seg_cli")
    cfg = root / "cfg.yaml"
    cfg.write_text(f"method: unet\ndata: {{kind: phantom, frames: 4, seed: 2}}\nheight: 64\n"
                   f"width: 96\nbatch_size: 2\nepochs: 1\nlr: 0.001\nout: {root / 'run'}\n")
    result = runner.invoke(app, ["seg", "train", "--config", str(cfg)])
    assert result.exit_code == 0, result.output
    return root, cfg, root / "run" / "last.pt"


def test_eval_predict_export(trained, tmp_path):
    root, cfg, ck = trained
    result = runner.invoke(app, ["seg", "eval", "--checkpoint", str(ck), "--config", str(cfg),
                                 "--out", str(tmp_path / "t.md")])
    assert result.exit_code == 0, result.output
    assert "| unet (run) |" in (tmp_path / "t.md").read_text()
    cv2.imwrite(str(tmp_path / "f.png"), np.zeros((70, 110, 3), np.uint8))
    result = runner.invoke(app, ["seg", "predict", "--checkpoint", str(ck), "--images",
                                 str(tmp_path / "f.png"), "--out", str(tmp_path / "p"),
                                 "--backend", "onnx"])
    assert result.exit_code == 0, result.output
    mask = cv2.imread(str(tmp_path / "p" / "mask" / "f.png"), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (70, 110) and set(np.unique(mask)) <= {0, 255}
    result = runner.invoke(app, ["seg", "export", "--checkpoint", str(ck), "--out",
                                 str(tmp_path / "s.onnx")])
    assert result.exit_code == 0, result.output
    assert float(result.output.split("difference")[1].split()[0]) < 1e-4


def test_bad_input(trained, tmp_path):
    _, cfg, _ = trained
    (tmp_path / "bad.pt").write_bytes(b"junk")
    result = runner.invoke(app, ["seg", "eval", "--checkpoint", str(tmp_path / "bad.pt"),
                                 "--config", str(cfg)])
    assert result.exit_code == 2 and "cannot read checkpoint" in result.output
    from radioguide.depth import M3Depth
    from radioguide.learn import save_checkpoint

    save_checkpoint(tmp_path / "depth.pt", M3Depth())
    result = runner.invoke(app, ["seg", "export", "--checkpoint", str(tmp_path / "depth.pt"),
                                 "--out", str(tmp_path / "x.onnx")])
    assert result.exit_code == 2 and "does not segment" in result.output
