"""ONNX export equals PyTorch; the predictor plugs into the AR surface; evaluation is exact."""

import numpy as np
import onnxruntime
import pytest
import torch

from radioguide.depth.inference import DepthInference, NetworkDepth, export_onnx
from radioguide.depth.methods import M3Depth, SADepth
from radioguide.errors import ConfigError, DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.learn.checkpoint import save_checkpoint
from radioguide.learn.evaluate import EvalProtocol, evaluate, evaluate_sgbm, format_table
from radioguide.phantom.stereo_data import PhantomStereo
from radioguide.surface.learned import DepthPredictor, learned_surface


@pytest.fixture(scope="module")
def pairs():
    return PhantomStereo(3, (64, 96), seed=5)


@pytest.mark.parametrize("method", [M3Depth, SADepth])
def test_onnx_runtime_gives_the_pytorch_depth(tmp_path, method):
    torch.manual_seed(0)
    model = method().eval()
    path = export_onnx(model, tmp_path / "m.onnx", 64, 96, focal_px=70.0, baseline_mm=5.0)
    x = torch.rand(2, model.in_channels, 64, 96, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        ref = DepthInference(model, 70.0, 5.0)(x).numpy()
    sess = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(["depth_mm"], {"images": x[:1].numpy()})[0]
    assert got.shape == (1, 1, 64, 96)
    assert np.max(np.abs(got - ref[:1]) / ref[:1]) < 1e-4


def test_predictor_backends_agree_and_feed_the_ar_surface(tmp_path, pairs):
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "ck.pt", SADepth(), train_config={"height": 64, "width": 96})
    left, right, K, b, _ = pairs.raw(0)
    torch_pred = NetworkDepth(tmp_path / "ck.pt", K[0, 0], b)
    onnx_pred = NetworkDepth(tmp_path / "ck.pt", K[0, 0], b, backend="onnx")
    assert isinstance(torch_pred, DepthPredictor)
    d_t, d_o = torch_pred.predict(left, right), onnx_pred.predict(left, right)
    assert d_t.shape == left.shape[:2] and np.max(np.abs(d_t - d_o) / d_t) < 1e-4
    cam = PinholeCamera(K=K, width=left.shape[1], height=left.shape[0])
    surface = learned_surface(torch_pred, left, cam, right)
    assert surface.coverage > 0.99 and np.all(surface.depth >= 30.0 - 1e-3)
    with pytest.raises(DataError, match="stereo"):
        torch_pred.predict(left)
    with pytest.raises(ConfigError, match="backend"):
        NetworkDepth(tmp_path / "ck.pt", K[0, 0], b, backend="tensorrt")


class _Oracle(M3Depth):
    """Outputs the sigmoid of the true disparity (left) and the left disparity as the right."""

    truth: torch.Tensor

    def forward(self, x):
        s = (self.config.min_depth_mm / self.truth.clamp_min(1.0)).clamp(0, 1)
        return [torch.cat([s, s], 1)] * 4


def test_evaluate_is_exact_for_the_true_depth(pairs):
    samples = [pairs[i] for i in range(len(pairs))]
    oracle = _Oracle()
    for i, s in enumerate(samples):
        oracle.truth = s["depth"][None]
        r = evaluate(oracle, [s], EvalProtocol(max_depth_mm=1e4, min_depth_mm=30.0))
        assert r.metrics["abs_rel"] < 1e-5 and r.metrics["a1"] == 1.0, i
    baseline = evaluate_sgbm(pairs, EvalProtocol())
    assert 0 < baseline.metrics["abs_rel"] < 0.2 and 0.3 < baseline.coverage <= 1.0
    table = format_table([("SGBM", "-", "-", baseline)], "title")
    assert "| Abs Rel |" in table and f"{baseline.metrics['abs_rel']:.3f}" in table
