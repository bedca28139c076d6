"""The saved gamma map: the numbers as the map holds them, the cloud and picture coloured."""

import numpy as np
import pytest

from radioguide.gamma.export import MAP_FILES, rate_colours, save_gamma_map
from tests.gamma.test_gamma_map import _scan, _src


def _read_ply(path):
    data = path.read_bytes()
    head, body = data.split(b"end_header\n", 1)
    n = int(next(ln for ln in head.decode().splitlines() if ln.startswith("element vertex"))
            .split()[-1])
    assert "property float rate_cps\nproperty float coverage_counts" in head.decode()
    rec = np.frombuffer(body, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"),
                                     ("g", "u1"), ("b", "u1"), ("rate_cps", "<f4"),
                                     ("coverage_counts", "<f4")], count=n)
    return rec


def test_saved_map_holds_the_rates_points_and_colours(tmp_path):
    import cv2

    gm = _scan([_src(-20.0, 5.0, 5.0)], n=300)
    written = save_gamma_map(gm, tmp_path)
    assert [p.name for p in written] == list(MAP_FILES)
    with np.load(tmp_path / "gamma_map.npz") as saved:
        rates = saved["rate_cps"]
        np.testing.assert_array_equal(rates, gm.values())
        np.testing.assert_array_equal(saved["points_mm"], gm.points)
        assert float(saved["background_cps"]) == pytest.approx(gm.background())
        assert int(saved["step_px"]) == 2
    read = np.isfinite(rates)
    assert 0 < read.sum() < read.size
    ply = _read_ply(tmp_path / "gamma_map.ply")
    assert len(ply) == read.sum()
    np.testing.assert_allclose(ply["z"], gm.points[read][:, 2], rtol=1e-6)
    hottest = int(np.argmax(rates[read]))  # over the source: red; at the background: blue
    coolest = int(np.argmin(np.abs(rates[read] - gm.background())))
    assert ply["r"][hottest] > ply["b"][hottest] and ply["b"][coolest] > ply["r"][coolest]
    png = cv2.imread(str(tmp_path / "gamma_map.png"))
    assert png.shape == (256, 320, 3)
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_rate_colours_run_from_blue_to_red():
    c = rate_colours(np.array([0.0, 5.0, 10.0, np.nan]), 0.0, 10.0)
    assert c.shape == (4, 3)
    assert c[0, 2] > c[0, 0] and c[2, 0] > c[2, 2]  # low blue, high red
    np.testing.assert_array_equal(c[3], c[0])  # unread at the low end
