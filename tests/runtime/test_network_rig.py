"""A depth network with one camera: the camera beside a copy of itself at the network's baseline."""

from __future__ import annotations

import numpy as np
import pytest

from radioguide.cli.session import network_rig
from radioguide.errors import DataError
from radioguide.runtime.surfaces import NetworkSurface
from radioguide.sim import LaparoscopeConfig


class _Plane:
    """A stand-in network: depth that grows down the rectified image, mm."""

    stereo = False

    def predict(self, left, right=None):
        h, w = left.shape[:2]
        return np.repeat(np.linspace(80.0, 120.0, h, dtype=np.float32)[:, None], w, axis=1)


def test_one_camera_runs_a_network_as_its_stereo_rig_without_toe_in_would():
    rig = LaparoscopeConfig(width=320, height=256, distortion=(-0.2, 0.05, 0, 0, 0)).rig()
    image = np.zeros((256, 320, 3), np.uint8)
    stereo = NetworkSurface(rig, _Plane()).estimate(image, None, None, None)
    mono = NetworkSurface(network_rig(rig.left, rig.baseline_mm), _Plane()).estimate(
        image, None, None, None)
    both = (stereo.depth > 0) & (mono.depth > 0)
    assert both.mean() > 0.8
    np.testing.assert_allclose(mono.depth[both], stereo.depth[both], rtol=1e-5)
    assert network_rig(rig, None) is rig
    with pytest.raises(DataError, match="--network-baseline-mm"):
        network_rig(rig.left, None)
