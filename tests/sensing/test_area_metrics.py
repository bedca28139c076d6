import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.sensing.area_metrics import depth_at, r2_score, sensing_area_scores


def test_2d_errors_and_r2_against_hand_computed_values():
    truth = np.array([[10.0, 10.0], [20.0, 30.0], [30.0, 20.0], [40.0, 40.0]])
    pred = truth + np.array([[3.0, 4.0], [0.0, 0.0], [-6.0, 8.0], [np.nan, np.nan]])
    s = sensing_area_scores(pred, truth)
    assert (s.n_frames, s.n_scored_2d) == (4, 3)  # the frame without a prediction is counted
    assert s.mean_px == pytest.approx(5.0) and s.median_px == pytest.approx(5.0)
    assert s.std_px == pytest.approx(np.std([5.0, 0.0, 10.0]))
    t3, p3 = truth[:3], pred[:3]
    ss_tot = ((t3 - t3.mean(0)) ** 2).sum(0)
    expected = np.mean(1 - ((t3 - p3) ** 2).sum(0) / ss_tot)
    assert s.r2 == pytest.approx(expected)
    assert r2_score(t3, p3) != pytest.approx(r2_score(p3, t3))  # order matters: true first
    with pytest.raises(DataError, match="do not vary"):
        r2_score(np.ones((3, 2)), np.zeros((3, 2)))


def test_3d_errors_use_the_depth_window():
    K = np.array([[100.0, 0, 50.0], [0, 100.0, 40.0], [0, 0, 1]])
    depth = np.full((80, 100), 100.0)
    depth[39:42, 59:62] = 0.0  # a 3 x 3 hole around (60, 40)
    truth = np.array([[50.0, 40.0], [60.0, 40.0]])
    pred = np.array([[60.0, 40.0], [60.0, 40.0]])
    s = sensing_area_scores(pred, truth, [depth, None], K)
    # 10 px at z = 100 mm and f = 100 px: 10 mm; the hole's pixel takes the window's median
    assert s.n_scored_3d == 1 and s.mean_mm == pytest.approx(10.0, abs=1e-9)
    assert depth_at(depth, (60, 40)) == 100.0  # median of the valid part of the 5 x 5 window
    big_hole = np.zeros((80, 100))
    assert np.isnan(depth_at(big_hole, (60, 40))) and np.isnan(depth_at(depth, (500, 5)))
    none = sensing_area_scores(pred, truth, [big_hole, big_hole], K)
    assert none.n_scored_3d == 0 and np.isnan(none.mean_mm)
    with pytest.raises(DataError, match="N x 2"):
        sensing_area_scores(pred[:1], truth)
