import math

import numpy as np

from radioguide.gamma.reading_log import ReadingLog


def _random_readings(rng, n):
    tips = rng.uniform(-40, 40, (n, 3)) + [0, 0, 95.0]
    axes = rng.normal(0, 0.3, (n, 3)) + [0, 0, 1.0]
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    dist = rng.uniform(15, 35, n)
    return tips, axes, dist


def test_the_log_holds_what_was_added_and_its_median_distance_is_numpys():
    rng = np.random.default_rng(0)
    log = ReadingLog(capacity=4)  # grows several times
    tips, axes, dist = _random_readings(rng, 301)
    for k in range(301):
        log.append(float(k), 0.04, tips[k], axes[k], tips[k] + dist[k] * axes[k], dist[k])
        if k in (0, 1, 2, 57, 58, 300):  # odd and even counts
            a, b = log.middle_distances()
            assert 0.5 * (a + b) == np.median(dist[:k + 1])
    assert log.n == 301 and np.array_equal(log.counts, np.arange(301.0))
    np.testing.assert_array_equal(log.tips, tips)
    np.testing.assert_array_equal(log.hits, tips + dist[:, None] * axes)
    log.clear()
    assert log.n == 0 and math.isnan(log.middle_distances()[0])


def test_queries_asked_again_see_the_readings_added_since():
    """The incremental answers equal a search over every reading (brute force)."""
    rng = np.random.default_rng(1)
    log = ReadingLog()
    tips, axes, dist = _random_readings(rng, 900)
    hits = tips + dist[:, None] * axes
    point = np.array([3.0, -4.0, 120.0])
    half = math.radians(20.0)
    for k in range(900):
        log.append(1.0, 0.04, tips[k], axes[k], hits[k], dist[k])
        if k % 150 == 149:
            n = k + 1
            near = log.sensed_within(point, 12.0)
            assert np.array_equal(near, np.nonzero(
                np.linalg.norm(hits[:n] - point, axis=1) <= 12.0)[0])
            v = point - tips[:n]
            d = np.linalg.norm(v, axis=1)
            angle = np.arccos(np.clip(np.sum(v * axes[:n], axis=1) / d, -1, 1))
            for radius, cone in ((2.5, half), (40.0, math.radians(110.0))):
                reach = cone + np.arcsin(np.minimum(1.0, radius / d)) + 1e-6
                truth = np.nonzero(angle <= reach)[0]
                assert np.array_equal(log.aimed_within(point, radius, cone), truth)


def test_a_query_about_a_drifting_point_looks_only_near_it_and_finds_what_brute_force_does():
    """A marker drifting a few tenths of a millimetre a refresh over a session's readings spread
    far and wide: each answer equals the search over every reading, and once the session's
    readings are in, a query about a new point tests the readings near it, not all of them."""
    rng = np.random.default_rng(2)
    log = ReadingLog()
    n = 6000
    tips = rng.uniform(-150, 150, (n, 3)) * [1, 1, 0] + [0, 0, 95.0]
    axes = rng.normal(0, 0.2, (n, 3)) + [0, 0, 1.0]
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    dist = rng.uniform(15, 35, n)
    hits = tips + dist[:, None] * axes
    half = math.radians(20.0)
    point = np.array([1.0, 2.0, 120.0])
    for k in range(n):
        log.append(1.0, 0.04, tips[k], axes[k], hits[k], dist[k])
        if k % 40 != 39:
            continue
        point = point + rng.normal(0, 0.3, 3) * [1, 1, 0]
        m = k + 1
        assert np.array_equal(log.sensed_within(point, 12.0), np.nonzero(
            np.linalg.norm(hits[:m] - point, axis=1) <= 12.0)[0])
        v = point - tips[:m]
        d = np.linalg.norm(v, axis=1)
        angle = np.arccos(np.clip(np.sum(v * axes[:m], axis=1) / d, -1, 1))
        reach = half + np.arcsin(np.minimum(1.0, 2.5 / d)) + 1e-6
        assert np.array_equal(log.aimed_within(point, 2.5, half), np.nonzero(angle <= reach)[0])
    # a new point whose grid points (4 and 32 mm) the last query's were
    moved = np.round(point / 4.0) * 4.0 + [0.3, -0.2, 0.0]
    before = log._tested
    found = log.sensed_within(moved, 12.0)
    assert np.array_equal(found, np.nonzero(np.linalg.norm(hits - moved, axis=1) <= 12.0)[0])
    near = np.linalg.norm(hits - moved, axis=1) <= 12.0 + 8.0
    assert 0 < log._tested - before <= near.sum() < n / 10


def test_the_bytes_held_count_the_kept_answers_of_the_queries():
    rng = np.random.default_rng(3)
    log = ReadingLog()
    tips, axes, dist = _random_readings(rng, 500)
    for k in range(500):
        log.append(1.0, 0.04, tips[k], axes[k], tips[k] + dist[k] * axes[k], dist[k])
    before = log.nbytes
    found = log.sensed_within(np.array([0.0, 0.0, 120.0]), 30.0)
    assert len(found) > 50 and log.nbytes - before >= found.nbytes  # and its grid points'
    log.clear()
    assert log.nbytes == log._data.nbytes
