"""The gamma map over OpenIGTLink: POLYDATA read back after the protocol's own layout."""

from __future__ import annotations

import socket
import struct
import time

import numpy as np

from radioguide.gamma.export import map_colours
from radioguide.igtl import IgtlServer, PipelineStreamer
from radioguide.igtl.polydata import GammaMapMessage
from tests.gamma.test_gamma_map import _scan, _src
from tests.igtl.test_igtl import _output, _wait_clients


def _parse(body: bytes):
    """A POLYDATA body, read per the OpenIGTLink 3.0 specification (big-endian)."""
    head = struct.unpack(">10I", body[:40])
    n_points, n_polygons, size_polygons, n_attributes = head[0], head[5], head[6], head[9]
    assert head[1:5] == (0, 0, 0, 0) and head[7:9] == (0, 0)  # no vertices, lines, strips
    at = 40
    points = np.frombuffer(body[at:at + 12 * n_points], ">f4").reshape(-1, 3)
    at += 12 * n_points
    polygons = np.frombuffer(body[at:at + size_polygons], ">u4").reshape(n_polygons, -1)
    at += size_polygons
    kinds = [struct.unpack(">HI", body[at + 6 * k:at + 6 * k + 6]) for k in range(n_attributes)]
    at += 6 * n_attributes
    names = []
    for _ in range(n_attributes):
        end = body.index(b"\0", at)
        names.append(body[at:end].decode())
        at = end + 1
    at += (at - (40 + 12 * n_points + size_polygons + 6 * n_attributes)) % 2  # padding
    data = []
    for kind, n in kinds:
        comps = kind >> 8
        data.append(np.frombuffer(body[at:at + 4 * comps * n], ">f4").reshape(n, comps))
        at += 4 * comps * n
    assert at == len(body)
    return points, polygons, kinds, names, data


def test_the_map_is_a_coloured_triangle_mesh_of_the_surface():
    gm = _scan([_src(-20.0, 5.0, 5.0)], n=300)
    points, polygons, kinds, names, data = _parse(GammaMapMessage(gm)._pack_content())
    known = gm.known
    np.testing.assert_allclose(points, gm.points[known], rtol=1e-6)
    # every grid square with four known corners: two triangles
    rows, cols = gm.grid_shape
    k = known.reshape(rows, cols)
    squares = int((k[:-1, :-1] & k[:-1, 1:] & k[1:, :-1] & k[1:, 1:]).sum())
    assert len(polygons) == 2 * squares and np.all(polygons[:, 0] == 3)
    assert polygons[:, 1:].max() < len(points)
    assert names == ["GammaRate", "GammaColour"]
    assert kinds == [(0x0100, len(points)), (0x0404, len(points))]  # scalar x1, RGBA x4
    rates, rgb = map_colours(gm)
    read = np.isfinite(rates[known])
    np.testing.assert_allclose(data[0][:, 0], np.nan_to_num(rates[known]), rtol=1e-6)
    np.testing.assert_allclose(data[1][read, :3], rgb[known][read] / 255.0, atol=1e-6)
    assert np.all((data[1] >= 0) & (data[1] <= 1)) and np.all(data[1][~read, 3] == 0.5)


def test_the_streamer_sends_the_map_to_slicer_every_n_frames():
    gm = _scan([_src(-20.0, 5.0, 5.0)], n=100)
    with IgtlServer(port=0) as server:
        raw = socket.create_connection(("127.0.0.1", server.port))
        _wait_clients(server, 1)
        with PipelineStreamer(server, image_every=0, gamma_map=lambda: gm, map_every=2) as s:
            for i in range(4):
                s.send(_output(i)[0], time.time())
        assert s.maps_sent == 3  # frames 1 and 3, and the end
        raw.settimeout(5.0)
        got, types = b"", []
        deadline = time.time() + 10
        while types.count("POLYDATA") < 3 and time.time() < deadline:
            got += raw.recv(1 << 20)
            while len(got) >= 58:
                kind = got[2:14].rstrip(b"\0").decode()
                size = struct.unpack(">Q", got[42:50])[0]
                if len(got) < 58 + size:
                    break
                types.append(kind)
                got = got[58 + size:]
        raw.close()
    assert types.count("POLYDATA") == 3 and "TRANSFORM" in types


def test_no_map_no_message():
    with IgtlServer(port=0) as server:
        s = PipelineStreamer(server, gamma_map=lambda: None)
        assert not s.send_map() and s.maps_sent == 0


def test_a_mosaic_sends_every_patch_in_the_tissue_frame():
    from radioguide.gamma import CountModel, GammaMap, GammaMosaic
    from tests.gamma.test_mosaic import SHIFT_MM, _plane_view

    first, _ = _plane_view(0.0)
    mosaic = GammaMosaic(GammaMap(first, CountModel(), step=4))
    second, T_b = _plane_view(SHIFT_MM)
    patch = mosaic.add_patch(second, T_b)
    points, polygons, _, _, data = _parse(GammaMapMessage(mosaic)._pack_content())
    n0, n1 = int(mosaic.first.known.sum()), int(patch.known.sum())
    assert len(points) == n0 + n1 == len(data[1])
    np.testing.assert_allclose(points[:n0], mosaic.first.points[mosaic.first.known], rtol=1e-6)
    np.testing.assert_allclose(points[n0:], patch.points[patch.known] + T_b[:3, 3], rtol=1e-6)
    # the second patch's triangles index its own points, after the first's
    assert polygons[:, 1:].max() == len(points) - 1
    assert (polygons[:, 1:].min(axis=1) >= n0).sum() > 0
