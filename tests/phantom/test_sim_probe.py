"""``--counts sim://``: the phantom's simulated probe counts at the tracked pose, in real time."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from radioguide.errors import ConfigError
from radioguide.gamma import CountModel
from radioguide.probe import is_stream_uri, open_count_source
from radioguide.tracking import TrackResult


def _output(T):
    from radioguide.runtime import FrameOutput

    track = TrackResult(True, "stereo", T)
    return FrameOutput(0, 0.0, track, None, None, 0, 0.0, [], {}, None)


@pytest.fixture()
def truth(tmp_path):
    """One 5 MBq source 8 mm under a surface facing the camera (-z), 120 mm away."""
    path = tmp_path / "truth.json"
    path.write_text(json.dumps({"sources": [{
        "position_mm": [0.0, 0.0, 128.0], "depth_mm": 8.0, "surface_above_mm": [0.0, 0.0, 120.0],
        "activity_mbq": 5.0}]}))
    return path


def test_sim_counts_at_the_tracked_pose_in_real_time(truth):
    uri = f"sim://?truth={truth}&rate=20&seed=3"
    assert is_stream_uri(uri)
    stream = open_count_source(uri).start()
    try:
        probe = stream.transport
        over = np.eye(4)
        over[:3, 3] = [0.0, 0.0, 95.0]  # 25 mm above the source, pointing at it (+z)
        probe.observe(_output(over))
        start = time.perf_counter()
        time.sleep(2.0)
        readings = stream.take()
        elapsed = time.perf_counter() - start
    finally:
        stream.close()
    model = CountModel()
    from radioguide.phantom.sim_probe import read_truth_sources

    expected = model.rate(over[:3, 3], over[:3, 2], read_truth_sources(truth))
    assert expected > 10 * model.background_cps
    # real time: 20 readings a second, each of 50 ms
    assert abs(len(readings) - 20 * elapsed) <= 3
    assert all(r.dwell_s == pytest.approx(0.05) for r in readings)
    total = sum(r.counts for r in readings)
    dwell = sum(r.dwell_s for r in readings)
    # Poisson: within 4 standard deviations of the count model's rate at that pose
    assert abs(total - expected * dwell) <= 4 * np.sqrt(expected * dwell)


def test_sim_refuses_bad_uris(truth, tmp_path):
    for uri, message in (("sim://", "give the sources"),
                         (f"sim://?truth={truth}&colour=red", "unknown option"),
                         (f"sim://?truth={truth}&rate=-1", "must be positive"),
                         (f"sim://?truth={tmp_path / 'none.json'}", "No such file")):
        with pytest.raises(ConfigError, match=message):
            open_count_source(uri)
