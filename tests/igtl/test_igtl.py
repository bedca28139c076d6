"""OpenIGTLink on loopback: a pyigtl client receives the pipeline's messages with their values."""

import socket
import time

import numpy as np
import pyigtl
import pytest

from radioguide.errors import DataError
from radioguide.geometry.se3 import make_transform, rotation_z
from radioguide.igtl import IgtlNames, IgtlServer, PipelineStreamer, check_device_name
from radioguide.runtime.frame import FrameOutput
from radioguide.sensing.intersect import SensingResult
from radioguide.tracking import TrackResult


def _output(frame, detected=True, counts=50, dwell=0.5):
    T = make_transform(rotation_z(0.3), np.array([1.0, -2.0, 80.0]))
    track = TrackResult(detected=detected, tracked_by="detection" if detected else "none",
                        **({"T_cam_probe": T} if detected else {}))
    sensing = SensingResult(True, point_mm=np.array([3.0, 4.0, 105.0])) if detected else None
    image = np.zeros((48, 64, 3), np.uint8)
    image[10, 20] = (255, 0, 0)
    return FrameOutput(frame, frame / 25, track, sensing, None, counts, dwell, [], {}, image), T


def _client(port):
    client = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=port)
    for _ in range(200):
        if client.is_connected():
            return client
        time.sleep(0.01)
    raise AssertionError("client did not connect")


def _wait_clients(server, n):
    for _ in range(200):
        if server.n_clients >= n:
            return
        time.sleep(0.01)
    raise AssertionError("server did not see the client")


def test_client_receives_transform_point_rate_image_and_tip():
    with IgtlServer(port=0) as server:
        streamer = PipelineStreamer(server, image_every=1)
        client = _client(server.port)  # connects after the tip was sent: still gets it
        _wait_clients(server, 1)
        out, T = _output(0)
        streamer.send(out, timestamp=1_700_000_000.25)
        probe = client.wait_for_message("ProbeToCamera", timeout=3)
        tip = client.wait_for_message("ProbeTipToProbe", timeout=3)
        point = client.wait_for_message("SensingPoint", timeout=3)
        rate = client.wait_for_message("CountRate", timeout=3)
        image = client.wait_for_message("ArView", timeout=3)
        client.stop()
    np.testing.assert_allclose(probe.matrix, T, atol=1e-4)
    assert probe.timestamp == pytest.approx(1_700_000_000.25, abs=1e-3)
    np.testing.assert_allclose(tip.matrix, np.eye(4))
    np.testing.assert_allclose(np.asarray(point.positions).reshape(-1)[:3], [3.0, 4.0, 105.0])
    assert rate.string == "100.0 cps"
    assert np.asarray(image.image).reshape(48, 64, 3)[10, 20].tolist() == [255, 0, 0]


def test_lost_probe_sends_no_transform_and_no_client_does_not_block():
    with IgtlServer(port=0, max_queue=4) as server:
        streamer = PipelineStreamer(server, image_every=0)
        start = time.perf_counter()
        for k in range(200):  # nobody listening
            streamer.send(_output(k)[0], timestamp=time.time())
        assert time.perf_counter() - start < 2.0
        client = _client(server.port)
        _wait_clients(server, 1)
        lost, _ = _output(1, detected=False, dwell=0.0)
        streamer.send(lost, timestamp=time.time())
        rate = client.wait_for_message("CountRate", timeout=3)
        assert rate.string == "no reading"
        assert client.wait_for_message("ProbeToCamera", timeout=0.3) is None
        # a client that stops reading: the pipeline still does not wait
        raw = socket.create_connection(("127.0.0.1", server.port))
        raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        _wait_clients(server, 2)
        start = time.perf_counter()
        for _ in range(300):
            server.send([pyigtl.ImageMessage(np.zeros((1, 256, 256, 3), np.uint8),
                                             device_name="Big")])
        assert time.perf_counter() - start < 5.0
        assert server.dropped > 0  # the stalled client's oldest messages went
        raw.close()
        client.stop()


def test_names_and_ports_are_checked():
    assert check_device_name("ProbeTipToProbe") == "ProbeTipToProbe"
    with pytest.raises(DataError, match="21 bytes"):
        IgtlNames(probe="A" * 21)
    with pytest.raises(DataError, match="ASCII"):
        check_device_name("Sondé")
    with IgtlServer(port=0) as server, pytest.raises(DataError, match="in use"):
        IgtlServer(port=server.port)
    assert server.host == "127.0.0.1"
