"""The geometric method on Jerry-layout frames: marked probe tracked, plain probe not."""

import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.sensing.geometric import geometric_sensing_points
from radioguide.sensing.jerry_folder import JerryFolder


def _dataset(root, probe):
    from dataclasses import replace

    from radioguide.sim.dataset import DatasetRequest, write_dataset
    from radioguide.sim.scene import LaparoscopeConfig, SceneConfig

    scene = replace(SceneConfig(), laparoscope=LaparoscopeConfig(width=640, height=512))
    write_dataset(DatasetRequest("coffbee", 6, seed=3, stage_steps=2, probe=probe, scene=scene),
                  root)
    return root


def test_marked_probe_gives_the_laser_point(tmp_path):
    root = _dataset(tmp_path / "marked", "marker")
    ds = JerryFolder(root, "all")
    geo = geometric_sensing_points(root, [f.frame_id for f in ds.frames])
    truth = np.array([f.target_px for f in ds.frames])
    assert geo.tracked.all() and geo.frames_per_s > 0
    err = np.linalg.norm(geo.points_px - truth, axis=1)
    assert np.median(err) < 3.0, err


def test_plain_probe_is_not_tracked_and_nothing_breaks(tmp_path):
    root = _dataset(tmp_path / "plain", "plain")
    ids = [f.frame_id for f in JerryFolder(root, "all").frames][:2]
    geo = geometric_sensing_points(root, ids)
    assert not geo.tracked.any() and np.isnan(geo.points_px).all()
    (root / "calibration.yaml").unlink()
    with pytest.raises(DataError, match="calibration"):
        geometric_sensing_points(root, ids)
