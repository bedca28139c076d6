import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.surface import SurfaceEstimate
from radioguide.surface.learned import DepthPredictor, learned_surface

CAM = PinholeCamera.from_fov(40, 30, 60.0)


class RelativeNet:
    """A stand-in monocular network: the true depth up to an unknown scale, with noise."""

    def __init__(self, truth: np.ndarray, scale: float) -> None:
        self.truth, self.scale = truth, scale

    def predict(self, left, right=None):
        rng = np.random.default_rng(0)
        return self.truth * self.scale * (1 + rng.normal(0, 0.01, self.truth.shape))


def test_monocular_prediction_is_scaled_to_the_reference():
    truth = np.linspace(80, 120, 40 * 30, dtype=np.float32).reshape(30, 40)
    net = RelativeNet(truth, 0.013)
    assert isinstance(net, DepthPredictor)
    sparse = np.zeros_like(truth)
    sparse[::5, ::5] = truth[::5, ::5]  # a few reference points (e.g. SfM)
    ref = SurfaceEstimate(sparse, CAM, "sfm")
    surf = learned_surface(net, np.zeros((30, 40, 3), np.uint8), CAM, scale_reference=ref)
    assert surf.method == "learned"
    assert np.median(np.abs(surf.depth - truth) / truth) < 0.015


def test_wrong_size_prediction_is_a_clear_error():
    net = RelativeNet(np.ones((10, 10), np.float32), 1.0)
    with pytest.raises(DataError, match="returned 10 x 10 px"):
        learned_surface(net, np.zeros((30, 40, 3), np.uint8), CAM)
