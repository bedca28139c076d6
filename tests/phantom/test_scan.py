"""Where the phantom puts its sources under a sweep."""

import numpy as np
import pytest

from radioguide.errors import ConfigError
from radioguide.phantom.scan import scatter_sources
from radioguide.sim import LaparoscopeConfig, Scene, SceneConfig


@pytest.fixture(scope="module")
def scene():
    return Scene(SceneConfig(seed=0, laparoscope=LaparoscopeConfig(width=160, height=128)))


def test_scattered_sources_lie_in_the_swept_box_apart_and_at_their_depths(scene):
    rng = np.random.default_rng(0)
    aimed = np.column_stack([rng.uniform(-30, 40, 300), rng.uniform(-20, 25, 300),
                             np.zeros(300)])
    spots = []
    for seed in range(20):
        sources = scatter_sources(scene, aimed, (5.0, 10.0), 2.0, np.random.default_rng(seed))
        centres = np.array([s.position_mm for s in sources])
        assert np.all(centres[:, 0] >= -22) and np.all(centres[:, 0] <= 32)
        assert np.all(centres[:, 1] >= -12) and np.all(centres[:, 1] <= 17)
        assert np.linalg.norm(centres[0, :2] - centres[1, :2]) >= 35.0
        for s, depth in zip(sources, (5.0, 10.0), strict=True):
            x, y, z = s.position_mm
            assert z == pytest.approx(float(scene.surface.height(x, y)) - depth)
        spots.append(centres[:, :2])
    # anywhere in the box, not at one place: the x of the first spreads over most of it
    xs = np.array(spots)[:, 0, 0]
    assert xs.max() - xs.min() > 25.0


def test_no_room_for_the_sources_is_a_config_error(scene):
    aimed = np.array([[0.0, 0.0, 0.0], [30.0, 20.0, 0.0]])
    with pytest.raises(ConfigError, match="no room"):
        scatter_sources(scene, aimed, (5.0, 10.0), 2.0, np.random.default_rng(0))
