"""Replaying a session: background surface updates and requests land on the same frames."""

from __future__ import annotations

import time

import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.geometry.stereo import load_stereo_calibration
from radioguide.marker import load_marker
from radioguide.runtime import (
    ArPipeline,
    Frame,
    FrameCountsSource,
    OutputList,
    PipelineConfig,
    RecordedControls,
    SessionControls,
    StereoSurface,
    run_session,
)
from radioguide.utils.frames import FrameSource
from tests.runtime.test_pipeline import _recording


class _SlowSurface(StereoSurface):
    """Stereo matching that takes 0.15 s more after the first surface (a busy machine)."""

    def estimate(self, left, right, current=None, rows=None):
        if current is not None:
            time.sleep(0.15)
        return super().estimate(left, right, current, rows)


class _Frames:
    """The recording's 4 frames three times over, 30 ms apart (a live pace)."""

    def __init__(self, root, pace_s):
        self.left = [f[2] for f in FrameSource(root / "left")]
        self.right = [f[2] for f in FrameSource(root / "right")]
        self.pace_s, self.end_reason = pace_s, "done"

    def __iter__(self):
        for i in range(12):
            time.sleep(self.pace_s)
            yield Frame(i, 0.04 * i, self.left[i % 4], self.right[i % 4])

    def annotate(self, frame, output):
        pass


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return _recording(tmp_path_factory.mktemp("replay"))


def _pipeline(root, schedule=None, async_=False):
    rig = load_stereo_calibration(root / "rig.yaml", image_size=(320, 256))
    config = PipelineConfig(surface_every=2, surface_async=async_, hot_every=1)
    return ArPipeline(rig, load_marker(root / "marker" / "marker.json").design, config,
                      surface_source=_SlowSurface(rig, config.stereo),
                      surface_schedule=schedule)


def _json(outputs):
    from radioguide.utils.jsonio import dumps_clean

    rows = [o.to_json() for o in outputs]
    for r in rows:
        r.pop("latency_ms")
    return [dumps_clean(r) for r in rows]


def test_a_replay_installs_each_background_surface_where_the_session_did(recording):
    counts = FrameCountsSource(np.full(12, 6), np.full(12, 0.04))
    live, controls = OutputList(), SessionControls()

    class _Requests(OutputList):  # a person pressing buttons during the session
        def write(self, frame, output):
            if frame.index == 3:
                controls.request("background")
            if frame.index == 7:
                controls.request("clear_map")

    run_session(_Frames(recording, 0.03), _pipeline(recording, async_=True),
                [live, _Requests()], counts, controls=controls)
    updates = {o.surface_update_from: o.frame for o in live.outputs
               if o.surface_update_from is not None}
    assert 0 in updates and len(updates) >= 2  # the first surface too, from frame 0
    assert all(at > src for src, at in updates.items() if src > 0)  # installed later
    assert [e["action"] for e in controls.events] == ["background", "clear_map"]
    assert [e["frame"] for e in controls.events] == [4, 8]
    # the background reading: frames 0-3's readings (6 counts / 40 ms each): 150 cps
    assert controls.events[0]["background_cps"] == pytest.approx(150.0)

    replayed = OutputList()
    pipe = _pipeline(recording, schedule=updates)
    run_session(_Frames(recording, 0.0), pipe, [replayed], counts,
                controls=RecordedControls(controls.events))
    assert _json(replayed.outputs) == _json(live.outputs)
    assert pipe.config.background_cps == pytest.approx(150.0)
    sensed = [o.sensing is not None and o.sensing.found for o in live.outputs]
    assert sum(sensed[:8]) > 0  # readings before the map was cleared ...
    assert pipe.gamma_map is not None and pipe.gamma_map.n_readings == sum(sensed[8:])


def test_a_session_that_ended_before_its_first_surface_replays_without_one(recording):
    """A live session cut short while its first surface was still being matched installed
    none (no frame has ``surface_update_from``): its replay installs none either, where it
    used to install the first surface at frame 0 (seen in a loaded test run)."""
    counts = FrameCountsSource(np.full(12, 6), np.full(12, 0.04))
    replayed = OutputList()
    pipe = _pipeline(recording, schedule={})
    run_session(_Frames(recording, 0.0), pipe, [replayed], counts)
    assert pipe.surface is None and len(replayed.outputs) == 12
    assert all(o.surface_update_from is None and o.sensing is None for o in replayed.outputs)


def test_controls_refuse_unknown_requests():
    with pytest.raises(DataError, match="unknown session action"):
        SessionControls().request("self-destruct")
    with pytest.raises(DataError, match="not a session event"):
        RecordedControls([{"frame": "x", "action": "background"}])
