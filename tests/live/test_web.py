"""The live web view, in a real headless browser (Debian's Chromium)."""

from __future__ import annotations

import json
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from radioguide.geometry.stereo import load_stereo_calibration
from radioguide.live import WebView
from radioguide.marker import load_marker
from radioguide.runtime import ArPipeline, Frame, SessionControls
from radioguide.utils.frames import FrameSource
from tests.browser import chromium as _chromium
from tests.runtime.test_pipeline import _recording


@pytest.fixture(scope="module")
def session_frame(tmp_path_factory):
    """One processed phantom frame with readings (15 counts over 0.4 s: 37.5 cps)."""
    root = _recording(tmp_path_factory.mktemp("web"))
    left, right = FrameSource(root / "left"), FrameSource(root / "right")
    rig = load_stereo_calibration(root / "rig.yaml", image_size=left.size)
    pipe = ArPipeline(rig, load_marker(root / "marker" / "marker.json").design)
    for (i, t, lf), (_, _, rf) in zip(left, right, strict=True):
        output = pipe.process(lf, rf, t, 15 if i == 0 else 0, 0.4 if i == 0 else 0.0)
        if output.track.detected:
            break
    assert output.track.detected and output.image is not None
    output.latency_s["capture_to_overlay"] = 0.042
    return pipe, Frame(i, t, lf, rf, extra={"dropped_before": 3}), output


def test_the_page_shows_the_video_and_the_count_readout_in_a_browser(session_frame, tmp_path):
    pipe, frame, output = session_frame
    controls = SessionControls()
    with WebView(0, controls=controls, figures=lambda: {"background_cps": 12.5}) as view:
        view.write(frame, output)
        assert view.url.startswith("http://127.0.0.1:")
        dom = _chromium(tmp_path, view.url, "--dump-dom").stdout
        shot = tmp_path / "view.png"
        _chromium(tmp_path, view.url, f"--screenshot={shot}")
        # the buttons post to the session's controls
        req = urllib.request.Request(view.url + "control/background", method="POST")
        assert json.loads(urllib.request.urlopen(req, timeout=5).read())["requested"] == \
            "background"
        with pytest.raises(urllib.error.HTTPError, match="404"):
            urllib.request.urlopen(urllib.request.Request(view.url + "control/explode",
                                                          method="POST"), timeout=5)
        state = json.loads(urllib.request.urlopen(view.url + "state.json", timeout=5).read())
    # the readout, after the page's script ran in the browser
    assert '<span id="rate">37.5</span>' in dom
    assert "3.0 x background (12.5 cps)" in dom and "tracked (" in dom
    assert '<span id="dropped">3</span>' in dom and "42 ms" in dom
    assert 'id="control-background"' in dom and 'id="control-clear_map"' in dom
    assert state["rate_cps"] == pytest.approx(37.5) and state["frame_counts"] == output.counts
    events = controls.apply(pipe, 1, 0.04)
    assert [e["action"] for e in events] == ["background"]
    # the screenshot holds the AR view (the MJPEG stream drawn by the browser)
    png = cv2.imread(str(shot))[..., ::-1]
    h, w = output.image.shape[:2]
    found = cv2.matchTemplate(png.astype(np.float32), output.image.astype(np.float32),
                              cv2.TM_CCOEFF_NORMED)
    assert found.max() > 0.9, found.max()  # the frame, at its size, near the top left
    y, x = np.unravel_index(np.argmax(found), found.shape)
    assert x < 40 and y < 40
    assert png[y:y + h, x:x + w].std() > 10  # not a blank box


def test_the_port_in_use_is_one_line(session_frame):
    with WebView(0) as view, pytest.raises(Exception, match="cannot listen"):
        WebView(view.port)
