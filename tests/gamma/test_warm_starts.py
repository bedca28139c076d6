"""The fits kept for the next refresh's source fits."""

import numpy as np

from radioguide.gamma.warm_starts import WarmStarts


def _fit(x: float):
    """A kept fit's likelihood (mean, covariance), source, depth and amplitude."""
    return (np.array([x, 0.0, 100.0]), np.eye(3), np.array([x, 0.0, 104.0]), 4.0, 1.0)


def _keep(starts, peak, place, readings=100):
    starts.keep(np.asarray(peak, float), place, readings, _fit(peak[0]), readings)


def test_a_place_is_found_by_the_nearest_peak_within_reach_and_replaced_by_a_near_one():
    starts = WarmStarts(within_mm=6.0, capacity=3)
    _keep(starts, [0.0, 0.0, 100.0], (10, 1))
    _keep(starts, [20.0, 0.0, 100.0], (50, 2))
    assert starts.near(np.array([4.0, 3.0, 100.0])).place == (10, 1)  # 5 mm away
    assert starts.near(np.array([5.0, 4.0, 100.0])) is None  # 6.4 mm
    assert starts.near(np.array([17.0, 0.0, 100.0])).place == (50, 2)
    _keep(starts, [1.0, 0.0, 100.0], (11, 1))  # the same hot spot's peak, moved
    kept = starts.near(np.array([0.0, 0.0, 100.0]))
    assert len(starts) == 2 and kept.place == (11, 1) and kept.fit[0][0] == 1.0
    starts.forget(np.array([19.0, 0.0, 100.0]))
    assert starts.near(np.array([20.0, 0.0, 100.0])) is None and len(starts) == 1


def test_the_oldest_place_goes_when_full_and_clear_drops_all():
    starts = WarmStarts(within_mm=1.0, capacity=2)
    for i in range(3):
        _keep(starts, [10.0 * i, 0.0, 0.0], (i, 0))
    assert len(starts) == 2 and starts.near(np.zeros(3)) is None
    assert starts.near(np.array([20.0, 0.0, 0.0])).place == (2, 0)
    starts.clear()
    assert len(starts) == 0 and starts.near(np.array([20.0, 0.0, 0.0])) is None


def test_a_place_is_beside_a_best_within_a_step_in_rows_and_columns():
    width = 100
    place = (60 * width + 80, 1)
    assert WarmStarts.beside(place, 63 * width + 77, 3, width)
    assert not WarmStarts.beside(place, 64 * width + 80, 3, width)  # four rows
    assert not WarmStarts.beside(place, 60 * width + 76, 3, width)  # four columns
    assert not WarmStarts.beside(place, 60 * width + 79 + width, 0, width)


def test_a_place_is_due_for_a_check_once_its_readings_grew_by_the_share():
    starts = WarmStarts(within_mm=6.0, capacity=3, recheck_growth=0.05)
    _keep(starts, [0.0, 0.0, 0.0], (10, 1), 1000)
    kept = starts.near(np.zeros(3))
    assert kept.checked_readings == 1000
    assert not starts.due(kept, 1050) and starts.due(kept, 1051)
    assert WarmStarts(6.0, 3).due(kept, 1001)  # no share: every fit checks


def test_a_kept_fit_stands_for_the_next_while_few_readings_came_and_the_peak_stayed():
    starts = WarmStarts(within_mm=6.0, capacity=3, refit_growth=0.05, refit_within_mm=1.0)
    _keep(starts, [0.0, 0.0, 0.0], None, 1000)  # a fit not sharper than the grid
    kept = starts.near(np.zeros(3))
    assert kept.place is None
    assert starts.fresh(kept, np.array([0.6, 0.6, 0.0]), 1050)
    assert not starts.fresh(kept, np.zeros(3), 1051)
    assert not starts.fresh(kept, np.array([0.8, 0.8, 0.0]), 1000)  # 1.13 mm
    assert not WarmStarts(6.0, 3).fresh(kept, np.zeros(3), 1000)  # no share: never
